"""Shared plumbing of the benchmark scripts: core pinning, the printed header, interleaved timing.

Import it before numpy and jax (``pin`` must run before their thread pools start, so that
every thread they create inherits the affinity):

    import _bench
    CORES = _bench.pin(_bench.cores_arg())

The scripts run as ``python benchmarks/NAME.py``, so this directory is on ``sys.path``.
"""

import os
import platform
import statistics
import sys
import time


def cores_arg(default="0"):
    """The ``--cores`` value from argv (comma list of CPU ids), read before argparse runs."""
    for i, a in enumerate(sys.argv):
        if a == "--cores" and i + 1 < len(sys.argv):
            return sys.argv[i + 1]
        if a.startswith("--cores="):
            return a.split("=", 1)[1]
    return default


def pin(cores: str):
    """Pin this process (and every thread and child started later) to ``cores``.

    ``cores`` is a comma list of CPU ids, or "all" to leave the affinity alone. BLAS
    thread counts follow the number of pinned cores, so numpy, SciPy and OpenBLAS-based
    peers cannot use more cores than locojax's XLA client.
    """
    if cores != "all":
        ids = {int(c) for c in cores.split(",")}
        os.sched_setaffinity(0, ids)
    n = len(os.sched_getaffinity(0))
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)
    return sorted(os.sched_getaffinity(0))


def pin_threads(cpus) -> None:
    """Set the CPU affinity of every thread of this process (and so of the threads they
    start) to ``cpus``. XLA's CPU runtime runs independent parts of one device's program
    on a thread pool, so a "one device" call can keep both cores of this machine busy;
    pinning its threads to one core makes it one device on one core."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), set(cpus))
        except (ProcessLookupError, PermissionError):  # a thread that ended meanwhile
            pass


def versions(names):
    import importlib.metadata as md

    out = []
    for n in names:
        try:
            out.append(f"{n} {md.version(n)}")
        except md.PackageNotFoundError:
            out.append(f"{n} (missing)")
    return ", ".join(out)


def header(title, packages, extra=()):
    """Lines naming the machine, the load, the pinning, thread settings and versions."""
    cpu = "?"
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    lines = [
        f"# {title}",
        f"# machine: {platform.machine()} {cpu}, {os.cpu_count()} CPUs, load avg "
        + " ".join(f"{v:.2f}" for v in os.getloadavg())
        + f"; {platform.platform()}, python {platform.python_version()}",
        f"# pinned to CPU(s) {sorted(os.sched_getaffinity(0))} with os.sched_setaffinity (threads and subprocesses inherit it); "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '-')}, "
        f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '').strip() or '(unset)'}",
        f"# versions: {versions(packages)}",
    ]
    lines += [f"# {e}" for e in extra]
    return "\n".join(lines)


def interleaved(fns, repeats, counts=None):
    """Time each of ``fns`` (name -> zero-argument callable) ``repeats`` times, round-robin.

    Round k calls every function once (those whose ``counts[name]`` is below k are left
    out), so a burst of load on the shared machine hits every method alike. Returns
    name -> list of seconds. Warm-up is the caller's business.
    """
    counts = counts or {}
    times = {name: [] for name in fns}
    for k in range(repeats):
        for name, fn in fns.items():
            if k >= counts.get(name, repeats):
                continue
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return times


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def rss_gib() -> float:
    """Peak resident memory of this process so far, GiB."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def make_paths(model, n: int, frames: int):
    """n line-arc-line paths (arc angles spread over -135..135 degrees), cropped to ``frames``."""
    import numpy as np

    from locojax.locomotion import path_from_spec

    h, v = float(model.pelvis_height), float(model.walking_speed)
    out = np.empty((n, frames, 3))  # filled in place: no list of longer paths held beside it
    for k, a in enumerate(np.linspace(-135.0, 135.0, n)):
        p = path_from_spec(f"line 4; arc 2 {a:.4f}; line 12", speed=v, fps=model.fps, height=h)
        if p.shape[0] < frames:
            raise RuntimeError(f"path of {p.shape[0]} frames is shorter than {frames}; lengthen the spec")
        out[k] = p[:frames]
    return out
