"""Cold-start and identification time of the command line, in fresh processes.

Each command runs as ``python -m locojax ...`` in a new process, first with an empty JAX
persistent compilation cache (a fresh ``XDG_CACHE_HOME``: what a new user sees), then
again with the cache that first run left ("warm cache"). Reported per command: wall-clock
seconds (median over ``--repeats``) and the CPU seconds the process used (user + system),
which is the steadier figure on a shared machine. Then identification on 4, 8 and 15
subject-16 trials, each in a fresh process with an empty cache: the first call ("cold")
and a second call in the same process ("warm in-process").

    python benchmarks/cold_start.py [--data DIR] [--repeats 3] [--only identify16 synthesize ...]

Commands: identify16 (the 15 subject-16 trials), identify07 (the six subject-07 walks),
evaluate11 (the pretrained model on 11 subject-16 trials), demo (``locojax demo``; it
identifies from subject 16 when the data are found), demo_nodata (what ``demo`` does
without data: the pretrained model walks the default path, BVH + GIF), synthesize (a
6 s walk, ``--path "line 8"``, BVH only).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import glob
import json
import os
import pathlib
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

_IDENTIFY_SCRIPT = r"""
import glob, json, sys, time
import jax.monitoring
compiles = [0]
jax.monitoring.register_event_duration_secs_listener(
    lambda e, d, **k: compiles.__setitem__(0, compiles[0] + (e == "/jax/core/compile/backend_compile_duration")))
t0 = time.perf_counter()
from locojax.cli import load_trials
import locojax.locomotion as loco
files = sorted(glob.glob(sys.argv[1] + "/16/*.amc"))[: int(sys.argv[2])]
motions = load_trials(files, sys.argv[1] + "/16/16.asf", show_progress=False)
t1, c1, n1 = time.perf_counter(), time.process_time(), compiles[0]
loco.identify_locomotion(motions)
t2, c2, n2 = time.perf_counter(), time.process_time(), compiles[0]
loco.identify_locomotion(motions)
t3, c3, n3 = time.perf_counter(), time.process_time(), compiles[0]
print(json.dumps({"import_load": t1 - t0, "cold": t2 - t1, "cold_cpu": c2 - c1, "warm": t3 - t2, "warm_cpu": c3 - c2,
                  "compiles_load": n1, "compiles_cold": n2 - n1, "compiles_warm": n3 - n2,
                  "frames": sum(int(m.n_frames) for m in motions)}))
"""


def _env(cache_home: str) -> dict:
    env = dict(os.environ)
    env["XDG_CACHE_HOME"] = cache_home
    env.pop("LOCOJAX_NO_CACHE", None)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run(args, env, cwd) -> tuple[float, float]:
    """(wall s, CPU s) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(args, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, args))} failed ({out.returncode}):\n{out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _commands(data: pathlib.Path, out: pathlib.Path) -> dict:
    s16 = sorted(glob.glob(str(data / "16" / "*.amc")))
    s07 = sorted(glob.glob(str(data / "07" / "*.amc")))
    py = [sys.executable, "-m", "locojax"]
    return {
        "identify16": py + ["identify", *s16, "--asf", str(data / "16" / "16.asf"), "--out", str(out / "m16.model")],
        "identify07": py + ["identify", *s07, "--asf", str(data / "07" / "07.asf"), "--out", str(out / "m07.model")],
        "evaluate11": py + ["evaluate", *s16[:11], "--asf", str(data / "16" / "16.asf"), "--json"],
        "demo": py + ["demo", "--data", str(data), "--out-dir", str(out)],
        "demo_nodata": py + ["synthesize", "--path", "line 3; arc 1.5 90; line 2", "--out", str(out / "d.bvh"),
                             "--gif", str(out / "d.gif")],
        "synthesize": py + ["synthesize", "--path", "line 8", "--out", str(out / "walk.bvh")],
    }


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "cmu"))
    ap.add_argument("--repeats", type=int, default=1, help="runs per command and cache state (median reported)")
    ap.add_argument("--only", nargs="+", default=None, help="commands to run (default: all)")
    ap.add_argument("--no-scaling", action="store_true", help="skip identify on 4, 8, 15 trials")
    args = ap.parse_args()
    data = pathlib.Path(args.data)

    import jax

    print(f"# locojax cold start; jax {jax.__version__}, python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores; load average at start {_load()}")
    print("# The data used in this project was obtained from mocap.cs.cmu.edu. The database was "
          "created with funding from NSF EIA-0196217.\n")
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp)
        cmds = _commands(data, out)
        names = args.only or list(cmds)
        print("| command | empty cache: wall s | CPU s | warm cache: wall s | CPU s |")
        print("|---|---|---|---|---|")
        for name in names:
            cold, warm = [], []
            for r in range(args.repeats):
                cache = tempfile.mkdtemp(dir=tmp)
                cold.append(_run(cmds[name], _env(cache), tmp))
                warm.append(_run(cmds[name], _env(cache), tmp))
            med = lambda xs, i: statistics.median(x[i] for x in xs)
            print(f"| {name} | {med(cold, 0):.1f} | {med(cold, 1):.1f} | {med(warm, 0):.1f} | {med(warm, 1):.1f} |",
                  flush=True)

        if not args.no_scaling:
            print("\n| subject-16 trials | frames | first identify (no cache): wall s | CPU s | compilations "
                  "| second, same process: wall s | CPU s | compilations |")
            print("|---|---|---|---|---|---|---|---|")
            for k in (4, 8, 15):
                rows = []
                for r in range(args.repeats):
                    env = _env(tempfile.mkdtemp(dir=tmp))
                    env["LOCOJAX_NO_CACHE"] = "1"
                    res = subprocess.run([sys.executable, "-c", _IDENTIFY_SCRIPT, str(data), str(k)], env=env,
                                         capture_output=True, text=True, check=True)
                    rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
                med = lambda key: statistics.median(r[key] for r in rows)
                print(f"| {k} | {rows[0]['frames']} | {med('cold'):.1f} | {med('cold_cpu'):.1f} | "
                      f"{rows[0]['compiles_cold']} | {med('warm'):.2f} | {med('warm_cpu'):.2f} | "
                      f"{rows[0]['compiles_warm']} |", flush=True)
    print(f"\n# load average at end {_load()} (2 cores: above 2 the figures are inflated)")


if __name__ == "__main__":
    main()
