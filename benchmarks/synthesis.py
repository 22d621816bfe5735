"""Synthesis throughput of the full body, in character-frames per second, per output kind.

locojax: ``synthesize_batch(model, paths, output=KIND, dtype=float32)`` with the pretrained
model: a jitted call that runs the gait generator (zig-zag with its stride-to-stride
variation, stride phase), the heading
from the path tangent, PS and the five chains (one linear system), the foot-plant
clean-up on the legs (``cleanup``) and one conversion of every joint rotation into
KIND, for batches of B paths of 10 s (1200 frames at 120 Hz); batches above ``--chunk``
use its ``chunk`` argument (paths per chunk and device): calls of a few chunks each,
streamed into host arrays (the host copy is part of the measured time).

Reference: the bare rollout of the same size, the five-chain cascade alone
(``locojax.simulate`` of ``chain_cascade``: 30 states, the cascade's 18 input columns,
[PS output; path features; 1], and 66 outputs; random inputs, the result left on the
device), in the same process, so every ratio is taken within one run on the same load.
It runs in one call in several ways, vmapped and ``lax.map``-ped over the streamed chunks
and over 32 and 16 paths at a time (as `synthesize_batch` maps a call's paths on a CPU),
and the fastest of them is the reference: a plain scan, one time step a scan step, as
the product's reference is defined. Synthesis itself rolls out the lifted recursion
(`simulate` with ``block``: 4 time steps a scan step, the outputs in one matrix product
after the scan, each chain's from its own states), so every table also gives the bare
rollout lifted the same way, and table 1 the ratio against it: what the rest of the
pipeline costs beside the best linear rollout locojax has.

Page faults. XLA's CPU runtime allocates each call's buffers with malloc, and glibc maps
blocks above its mmap threshold (32 MiB at most) afresh on every call, so a call with
large temporaries touches fresh pages every time: minor page faults, 4 KiB each, about
3 us each on the machine of the results file (64 paths, Euler output, one vmap: 11
thousand a call, 0.03 of its 0.12 s). Which program of a process pays them can change
with the heap's history, so the same program's time moved up to 1.3x between runs of
this script; table 1 prints the faults per warm call beside the times.

Tables, in one run:

1. Output kinds at ``--kinds-batch`` paths, one device on one core, with and without the
   clean-up, in one call and streamed in chunks of ``--chunk`` paths: char-frames/s and the
   ratio to the bare rollout (the same chunks) on the same core.
   With ``--fresh N``, table 1b: every row of table 1 again, each alone in a fresh process
   (what one user's program gets; the heap's state there is that row's own), N rounds,
   the median of the processes' warm medians.
2. Euler output with the clean-up at each of ``--batches``: one device on one core, one
   device free to use every core, and ``--devices`` devices (forced host devices on a CPU:
   ``--xla_force_host_platform_device_count``, set here before JAX starts) on every core,
   with the bare rollout at each size.
3. Memory: XLA's compiled temporary buffers per character-frame of one call (with and
   without the clean-up), and the peak RSS (VmHWM) of a fresh process that makes
   ``--memory-batch`` paths and synthesises them chunked, with and without the clean-up.

Threads: the process is pinned with ``os.sched_setaffinity`` to ``--cores`` (default: all
CPUs) before numpy and jax start, and XLA's Eigen pool is off
(``--xla_cpu_multi_thread_eigen=false``). That does not make one device one core: XLA's
CPU runtime runs independent parts of a device's program on its own thread pool (one
device kept 1.6 of this machine's two cores busy, measured), so the rows that say "one
core" pin every thread of the process to the first CPU around each call
(`_bench.pin_threads`), and every row reports the CPUs it kept busy (CPU seconds per wall
second of its warm runs).

    python benchmarks/synthesis.py [--batches 1 64 1024 8192] [--kinds-batch 1024] [--devices 2]

Warm times are medians of interleaved runs (locojax kind, bare); compile time is the first
call minus the warm median. Synthesis runs in float32: its compiled program holds no
float64 operation but the model parameters it casts. The vectorised numpy peer of the
same maths is ``benchmarks/synthesis_numpy.py``.
"""

import os
import sys

import _bench

CORES = _bench.pin(_bench.cores_arg("all"))
ALL_CPUS = tuple(CORES)
ONE_CPU = ALL_CPUS[:1]


def _flag_arg(name, default):
    for i, a in enumerate(sys.argv):
        if a == name and i + 1 < len(sys.argv):
            return sys.argv[i + 1]
    return default


if "--memory-probe" not in sys.argv and "--row-probe" not in sys.argv:
    _n_dev = int(_flag_arg("--devices", "2"))
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n_dev}"
    ).strip()
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import argparse
import json
import resource
import statistics
import subprocess
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import locojax
from locojax import simulate
from locojax.locomotion import (
    OUTPUT_KINDS,
    chain_cascade,
    load_pretrained,
    synthesize_batch,
)
from locojax.locomotion._batch import _SCAN_BLOCK as LIFT  # time steps per scan step of synthesis's rollout


# ----------------------------------------------------------------------------- timing


def bare_fn(model, chunk, block=1):
    """The five-chain cascade alone (locojax.simulate), vmapped (``chunk`` at a time);
    ``block`` > 1: simulate's lifted recursion, ``block`` steps a scan step.

    The cascade is the one synthesis rolls out: its input is the chain input
    [PS output (3); path features] and the constant 1, as in `drive`."""
    cas = chain_cascade(model.chains, model.neck_columns, model.preset, 3 + model.preset.n_features)
    cas = jax.tree_util.tree_map(lambda a: a.astype(jnp.float32) if eqx.is_inexact_array(a) else a, cas)
    x0 = jnp.zeros(cas.nstates, jnp.float32)

    @jax.jit
    def run(w):
        one = lambda wb: simulate(cas, wb, x0, block=block)
        return jax.vmap(one)(w) if chunk is None else jax.lax.map(one, w, batch_size=chunk)

    return run, cas.ninputs


def bare_chunks(B: int, chunk: int | None) -> list:
    """The bare rollout's variants at B paths, each one call: a plain vmap, in the streamed
    ``chunk``s (``lax.map``) when given, and mapped 32 and 16 paths at a time, as
    `synthesize_batch` maps the paths of a call on a CPU; the fastest is the reference."""
    return [None] + ([chunk] if chunk else []) + [c for c in (32, 16) if c < B and c != chunk]


def timed(fns: dict, repeats: int, budget: float, cpus: dict | None = None) -> dict:
    """First call and warm runs of each zero-argument callable, warm runs interleaved.

    ``cpus`` (name -> CPU ids) pins every thread of the process to those CPUs around each
    call of that callable (`_bench.pin_threads`); the others run on ``ALL_CPUS``. Returns
    name -> (first call s, warm median s, warm runs, CPU s per wall s of the warm runs,
    minor page faults per warm run: fresh pages that XLA's buffers touch, which glibc
    handed back to the OS after an earlier call; 4 KiB each, a few microseconds each).
    """
    cpus = cpus or {}
    first = {}
    for k, f in fns.items():
        _bench.pin_threads(cpus.get(k, ALL_CPUS))
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        first[k] = time.perf_counter() - t0
    warm = {k: [] for k in fns}
    busy = {k: [] for k in fns}
    faults = {k: [] for k in fns}
    start = time.perf_counter()
    while min(len(v) for v in warm.values()) < repeats and (
        min(len(v) for v in warm.values()) < 2 or time.perf_counter() - start < budget
    ):
        for k, f in fns.items():
            _bench.pin_threads(cpus.get(k, ALL_CPUS))
            t0, c0, p0 = time.perf_counter(), time.process_time(), _minor_faults()
            out = f()
            jax.block_until_ready(out)
            wall = time.perf_counter() - t0
            faults[k].append(_minor_faults() - p0)
            warm[k].append(wall)
            busy[k].append((time.process_time() - c0) / wall)
            del out
    _bench.pin_threads(ALL_CPUS)
    return {
        k: (first[k], statistics.median(warm[k]), len(warm[k]), statistics.median(busy[k]), statistics.median(faults[k]))
        for k in fns
    }


def _minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def temp_bytes(model, paths, kind, cleanup) -> tuple[int, int]:
    """XLA's temporary and output buffer sizes of one compiled call on ``paths`` (one device),
    its paths mapped as `synthesize_batch` maps them on a CPU."""
    from locojax.locomotion._batch import _batch_jit, _map_paths
    from locojax.locomotion._footplant import cleanup_options
    from locojax.locomotion._synthesis import ps_cascade

    cleanup = cleanup_options(cleanup)  # True / False -> the options `_batch_jit` takes
    inner = _map_paths(paths.shape[1], kind, cleanup, jnp.float32, "cpu")
    params, static = eqx.partition(model, eqx.is_array)
    joint = ps_cascade(model, model.preset.n_features, host=True)
    f = jax.jit(lambda p, x: _batch_jit(eqx.combine(p, static), joint, x, kind, cleanup, None, jnp.float32, inner))
    m = f.lower(params, jnp.asarray(paths, jnp.float32)).compile().memory_analysis()
    return int(m.temp_size_in_bytes), int(m.output_size_in_bytes)


def hwm_gib() -> float:
    """This process's peak RSS (VmHWM: unlike ru_maxrss, not inherited from the parent)."""
    with open("/proc/self/status") as f:
        kib = next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM:"))
    return kib / 2**20


def memory_probe(B: int, frames: int, kind: str, chunk: int, cleanup: bool) -> None:
    """Run in a fresh process: one chunked synthesis, print peak RSS as JSON."""
    model = load_pretrained()
    base = hwm_gib()
    paths = _bench.make_paths(model, B, frames)
    with_paths = hwm_gib()
    t0 = time.perf_counter()
    res = synthesize_batch(model, paths, output=kind, chunk=chunk, cleanup=cleanup)
    jax.block_until_ready(res)
    took = time.perf_counter() - t0
    out_b = sum(a.nbytes for a in jax.tree_util.tree_leaves(res))
    print(json.dumps({"peak_rss_gib": hwm_gib(), "rss_before_gib": base, "rss_with_paths_gib": with_paths,
                      "paths_gib": paths.nbytes / 2**30, "output_gib": out_b / 2**30, "seconds": took}))


def row_probe(kind: str, cleanup: bool, B: int, frames: int, repeats: int) -> None:
    """Run in a fresh process: one row of table 1 alone (``kind`` an output kind, or
    ``bare`` / ``bareN``: the bare rollout as a vmap / N paths at a time, ``lifted``: the
    bare rollout lifted as synthesis rolls out, a vmap), one device;
    print the first call's and the warm median's seconds and the faults per warm call."""
    model = load_pretrained()
    T = frames
    if kind == "lifted":
        bare, width = bare_fn(model, None, LIFT)
        w = jnp.asarray(np.random.default_rng(0).standard_normal((B, T, width)), jnp.float32)
        f = lambda: bare(w)  # noqa: E731
    elif kind.startswith("bare"):
        bare, width = bare_fn(model, int(kind[4:]) if kind[4:] else None)
        w = jnp.asarray(np.random.default_rng(0).standard_normal((B, T, width)), jnp.float32)
        f = lambda: bare(w)  # noqa: E731
    else:
        paths = jnp.asarray(_bench.make_paths(model, B, T), jnp.float32)
        f = lambda: synthesize_batch(model, paths, output=kind, cleanup=cleanup, devices=jax.devices()[:1])  # noqa: E731
    first, warm, n, _, faults = timed({kind: f}, repeats, float("inf"))[kind]
    print(json.dumps({"first": first, "warm": warm, "runs": n, "faults": faults}))


def fresh_table(args, B: int, T: int) -> None:
    """Table 1 again, every row alone in its own fresh process (what one user's program
    gets), ``--fresh`` rounds of all rows: the median of the processes' warm medians."""
    rows = [("bare", False), ("bare32", False), ("bare16", False), ("lifted", False)]
    rows += [(k, c) for c in (False, True) for k in OUTPUT_KINDS]
    got = {r: [] for r in rows}
    for _ in range(args.fresh):
        for kind, cleanup in rows:
            cmd = [sys.executable, __file__, "--cores", str(ONE_CPU[0]), "--row-probe", kind, str(int(cleanup)),
                   str(B), str(T), str(args.repeats)]
            out = subprocess.run(cmd, capture_output=True, text=True, check=False)
            try:
                got[(kind, cleanup)].append(json.loads(out.stdout.strip().splitlines()[-1]))
            except (IndexError, ValueError):
                print(f"# row probe {kind} failed: {(out.stdout + out.stderr)[-2000:]}")
                return
    med = {r: statistics.median(p["warm"] for p in v) for r, v in got.items()}
    ref, lifted = min(med[r] for r in rows[:3]), med[("lifted", False)]
    print(f"\n## 1b. Output kinds, batch {B} x {T} frames, every row alone in a fresh process on one core "
          f"(CPU {ONE_CPU[0]}), {args.fresh} rounds: the median over the processes of each one's warm median; "
          "every ratio against the fastest bare rollout (a plain scan) and against the lifted one\n")
    print("| output | clean-up | warm s: median (min-max) | page faults per call (median) | char-frames/s | / bare rollout |"
          " / lifted bare rollout |")
    print("|---|---|---|---|---|---|---|")
    for kind, cleanup in rows:
        v = got[(kind, cleanup)]
        w = [p["warm"] for p in v]
        name = {"bare": "bare cascade rollout (vmap)", "bare32": "bare cascade rollout (32 paths at a time)",
                "bare16": "bare cascade rollout (16 paths at a time)",
                "lifted": f"bare cascade rollout, lifted ({LIFT} steps a scan step, vmap)"}.get(kind, kind)
        bare = kind.startswith("bare") or kind == "lifted"
        print(f"| {name} | {'-' if bare else ('yes' if cleanup else 'no')} | "
              f"{med[(kind, cleanup)]:.3g} ({min(w):.3g}-{max(w):.3g}) | "
              f"{statistics.median(p['faults'] for p in v):.0f} | {fmt(B * T / med[(kind, cleanup)])} | "
              f"{ref / med[(kind, cleanup)]:.2f} | {lifted / med[(kind, cleanup)]:.2f} |", flush=True)


def fmt(x) -> str:
    return f"{x:.3g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 8192])
    ap.add_argument("--kinds-batch", type=int, default=1024, help="batch of the output-kind table")
    ap.add_argument("--frames", type=int, default=1200, help="frames per path (1200 = 10 s at 120 Hz)")
    ap.add_argument("--chunk", type=int, default=128, help="paths per chunk and device for batches larger than this")
    ap.add_argument("--devices", type=int, default=2, help="forced host devices (CPU) for the multi-device rows")
    ap.add_argument("--repeats", type=int, default=3, help="warm runs per row (at most)")
    ap.add_argument("--budget", type=float, default=30.0, help="seconds of warm runs per row (at least 2 rounds)")
    ap.add_argument("--memory-batch", type=int, default=8192, help="paths of the fresh-process memory probe (0: skip)")
    ap.add_argument("--cores", default="all", help="CPU ids to pin to, comma list, or 'all' (default)")
    ap.add_argument("--fresh", type=int, default=0,
                    help="rounds of table 1b: every row of table 1 alone in a fresh process (0: skip)")
    ap.add_argument("--memory-probe", nargs=5, metavar=("B", "FRAMES", "KIND", "CHUNK", "CLEANUP"), help=argparse.SUPPRESS)
    ap.add_argument("--row-probe", nargs=5, metavar=("KIND", "CLEANUP", "B", "FRAMES", "REPEATS"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_probe:
        B, frames, kind, chunk, cleanup = args.memory_probe
        return memory_probe(int(B), int(frames), kind, int(chunk), cleanup == "1")
    if args.row_probe:
        kind, cleanup, B, frames, repeats = args.row_probe
        return row_probe(kind, cleanup == "1", int(B), int(frames), int(repeats))

    devs = jax.local_devices()
    print(
        _bench.header(
            "Full-body synthesis throughput: locojax synthesize_batch per output kind against the bare cascade rollout, float32",
            ["jax", "jaxlib", "equinox", "numpy"],
            [f"locojax {locojax.__version__}, backend {jax.default_backend()}, devices {devs}"],
        )
    )
    model = load_pretrained()  # float64; synthesize_batch casts it to float32 inside the call
    T = args.frames
    n_max = max(max(args.batches), args.kinds_batch)
    paths = _bench.make_paths(model, n_max, T)
    rng = np.random.default_rng(0)

    def pick(B):
        return paths[np.linspace(0, paths.shape[0] - 1, B).round().astype(int)]  # spread of arc angles

    def chunk_for(B, n_dev=1):
        return args.chunk if B > args.chunk * n_dev else None

    # -- table 1: output kinds, in one call and streamed in chunks
    B = args.kinds_batch
    sel = jnp.asarray(pick(B), jnp.float32)
    modes = {"call": None, "streamed": chunk_for(B)} if chunk_for(B) else {"call": None}
    fns = {}
    variants = bare_chunks(B, modes.get("streamed"))
    for c in variants:
        bare, width = bare_fn(model, c)
        w = jnp.asarray(rng.standard_normal((B, T, width)), jnp.float32)
        fns[("bare", c)] = lambda bare=bare, w=w: bare(w)
    lifted, _ = bare_fn(model, None, LIFT)
    fns[("bare", "lifted")] = lambda: lifted(w)
    for cleanup in (False, True):
        for kind in OUTPUT_KINDS:
            for mode, chunk in modes.items():
                fns[(kind, cleanup, mode)] = lambda k=kind, c=cleanup, ch=chunk: synthesize_batch(
                    model, sel, output=k, cleanup=c, chunk=ch, devices=devs[:1]
                )
    res = timed(fns, args.repeats, args.budget, {k: ONE_CPU for k in fns})
    bare_rate = max(B * T / res[("bare", c)][1] for c in variants)  # the fastest plain scan
    lifted_rate = B * T / res[("bare", "lifted")][1]
    print(f"\n## 1. Output kinds, batch {B} x {T} frames, one device on one core (CPU {ONE_CPU[0]}): one call "
          "(output left on the device, as the bare rollout's)"
          + (f" and streamed, chunks of {modes['streamed']} into host arrays" if "streamed" in modes else "")
          + "; every ratio against the fastest bare rollout (a plain scan) and against the lifted one"
          + " (char-frames/s; warm medians, interleaved; CPUs busy: CPU seconds per wall second; page faults: "
          "minor faults per warm call, the fresh 4 KiB pages its buffers touched)\n")
    cols = ("| output | clean-up | one call: compile s | warm s (runs) | CPUs busy | page faults | char-frames/s |"
            " / bare rollout | / lifted bare rollout |")
    if "streamed" in modes:
        cols += " streamed: warm s | char-frames/s | / bare rollout |"
    print(cols)
    print("|---" * (cols.count("|") - 1) + "|")

    def cells(res, key):
        f, m, n, u, pf = res[key if key[0] == "bare" else key + ("call",)]
        rate = B * T / m
        row = (f" {max(f - m, 0):.1f} | {m:.3g} ({n}) | {u:.2f} | {pf:.0f} | {fmt(rate)} | {rate / bare_rate:.2f} |"
               f" {rate / lifted_rate:.2f} |")
        if "streamed" in modes and key[0] == "bare":
            row += " - | - | - |"
        elif "streamed" in modes:
            m = res[key + ("streamed",)][1]
            row += f" {m:.3g} | {fmt(B * T / m)} | {B * T / m / bare_rate:.2f} |"
        return row

    for c in variants + ["lifted"]:
        how = {None: "vmap", "lifted": f"lifted: {LIFT} steps a scan step, vmap"}.get(c, f"{c} paths at a time")
        print(f"| bare cascade rollout ({how}) | - |" + cells(res, ("bare", c)))
    for cleanup in (False, True):
        for kind in OUTPUT_KINDS:
            print(f"| {kind} | {'yes' if cleanup else 'no'} |" + cells(res, (kind, cleanup)), flush=True)
    del fns, res
    if args.fresh:
        fresh_table(args, B, T)

    # -- table 2: batch sizes, one and all devices
    nd, nc = len(devs), len(ALL_CPUS)
    print(f"\n## 2. Euler angles (BVH orders) with the clean-up, {T} frames per path: one device on one core, "
          f"one device on all {nc} cores, {nd} devices on {nc} cores (char-frames/s; warm medians, interleaved; "
          "CPUs busy: CPU seconds per wall second)\n")
    cols = ("| batch | chunk per device | bare rollout (fastest), 1 core | 1 device, 1 core: compile s | char-frames/s | / bare |"
            f" 1 device, {nc} cores | CPUs busy | {nd} devices, {nc} cores: compile s | char-frames/s | CPUs busy |"
            f" {nd} dev / 1 dev on 1 core | {nd} dev / 1 dev on {nc} cores |")
    print(cols)
    print("|---" * (cols.count("|") - 1) + "|")
    for B in args.batches:
        sel = jnp.asarray(pick(B), jnp.float32)
        c1, cn = chunk_for(B), chunk_for(B, nd)

        def one(sel=sel, c1=c1):
            return synthesize_batch(model, sel, chunk=c1, devices=devs[:1])

        fns = {"one": one, "one_all": one}
        for c in bare_chunks(B, c1):
            bare, width = bare_fn(model, c)
            w = jnp.asarray(rng.standard_normal((B, T, width)), jnp.float32)
            fns[("bare", c)] = lambda bare=bare, w=w: bare(w)
        if nd > 1 and B >= nd:
            fns["all"] = lambda: synthesize_batch(model, sel, chunk=cn, devices=devs)
        res = timed(fns, args.repeats, args.budget, {k: ONE_CPU for k in fns if k != "one_all" and k != "all"})
        rb = max(B * T / res[("bare", c)][1] for c in bare_chunks(B, c1))  # the fastest variant
        (f1, m1, *_), (_, m1a, _, u1a, _) = res["one"], res["one_all"]
        row = (f"| {B} | {c1 or '-'} | {fmt(rb)} | {max(f1 - m1, 0):.1f} | {fmt(B * T / m1)} | {B * T / m1 / rb:.2f} |"
               f" {fmt(B * T / m1a)} | {u1a:.2f} |")
        if "all" in res:
            fa, ma, _, ua, _ = res["all"]
            row += f" {max(fa - ma, 0):.1f} | {fmt(B * T / ma)} | {ua:.2f} | {m1 / ma:.2f}x | {m1a / ma:.2f}x |"
        else:
            row += " - | - | - | - | - |"
        print(row + f" peak RSS so far {_bench.rss_gib():.2f} GiB", flush=True)
        del fns, res

    # -- table 3: memory
    print("\n## 3. Memory (float32, Euler output; XLA's buffer assignment of one compiled call, its paths mapped "
          "as synthesize_batch maps them)\n")
    print("| paths in the call | clean-up | temporaries MiB | temporaries per char-frame KiB | outputs per char-frame B |")
    print("|---|---|---|---|---|")
    for B in (64, args.chunk):
        for cleanup in (False, True):
            tmp, outb = temp_bytes(model, pick(B), "euler", cleanup)
            print(f"| {B} | {'yes' if cleanup else 'no'} | {tmp / 2**20:.0f} | {tmp / (B * T) / 1024:.2f} | "
                  f"{outb / (B * T):.0f} |")
    if args.memory_batch:
        for cleanup in (False, True):
            cmd = [sys.executable, __file__, "--cores", args.cores, "--memory-probe", str(args.memory_batch), str(T),
                   "euler", str(args.chunk), str(int(cleanup))]
            out = subprocess.run(cmd, capture_output=True, text=True, check=False)
            try:
                probe = json.loads(out.stdout.strip().splitlines()[-1])
                print(f"\n# fresh process, {args.memory_batch} paths x {T} frames, euler, clean-up "
                      f"{'yes' if cleanup else 'no'}, chunk {args.chunk}, one device: peak RSS (VmHWM) "
                      f"{probe['peak_rss_gib']:.2f} GiB (after import and model load {probe['rss_before_gib']:.2f}, "
                      f"with the paths {probe['rss_with_paths_gib']:.2f}: paths {probe['paths_gib']:.2f}, outputs "
                      f"{probe['output_gib']:.2f} GiB), {probe['seconds']:.1f} s with compile")
            except (IndexError, ValueError, KeyError):
                print(f"\n# memory probe failed: {(out.stdout + out.stderr)[-2000:]}")
    print(f"# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
