"""Batch synthesis across hosts: one ``jax.distributed`` process per host, each writing its files.

Every process builds the same list of ``--paths`` line-arc-line paths (arc angles spread
over -135..135 degrees, ``--frames`` frames each), takes its contiguous slice
(``distributed_shard``), synthesises it on its own local devices (``synthesize_batch``,
data-parallel over them) and writes ``walks_<first path index>.npz`` into ``--out`` with
``paths``, ``full_paths``, ``pelvis`` and ``chain0`` .. ``chain4`` in the ``--output``
kind. No data crosses hosts; the coordinator only starts the processes together.

On two hosts (run the same command on each, ``--process-id`` 0 and 1)::

    python benchmarks/distributed_synthesis.py --coordinator host0:12345 --num-processes 2 \\
        --process-id 0 --paths 8192 --chunk 128 --out walks/

Without ``--coordinator`` it runs as a single process.
"""

import argparse
import os
import pathlib
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--coordinator", help="host:port of process 0 (omit for one process)")
    ap.add_argument("--num-processes", type=int, default=1)
    ap.add_argument("--process-id", type=int, default=0)
    ap.add_argument("--paths", type=int, default=64, help="paths in all, over every process")
    ap.add_argument("--frames", type=int, default=1200, help="frames per path (120 Hz)")
    ap.add_argument("--output", default="euler", help="output kind (locojax.locomotion.OUTPUT_KINDS)")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--chunk", type=int, default=None, help="paths per chunk and device")
    ap.add_argument("--no-cleanup", action="store_true", help="skip the foot-plant clean-up")
    ap.add_argument("--out", required=True, help="directory for this process's .npz file")
    args = ap.parse_args(argv)

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if args.coordinator:
        jax.distributed.initialize(
            coordinator_address=args.coordinator, num_processes=args.num_processes, process_id=args.process_id
        )
    import jax.numpy as jnp
    import numpy as np

    from locojax.locomotion import (
        distributed_shard,
        load_pretrained,
        path_from_spec,
        synthesize_batch,
    )

    model = load_pretrained()
    h, v = float(model.pelvis_height), float(model.walking_speed)
    part = distributed_shard(args.paths)
    angles = np.linspace(-135.0, 135.0, args.paths)[part]
    specs = [f"line 1; arc 1.5 {a:.4f}; line 12" if abs(a) > 1e-3 else "line 14.5" for a in angles]
    paths = np.stack([path_from_spec(s, speed=v, fps=model.fps, height=h)[: args.frames] for s in specs])
    t0 = time.perf_counter()
    # seeds by global path index: every character of every process varies its own way
    res = synthesize_batch(model, paths, output=args.output, dtype=getattr(jnp, args.dtype), chunk=args.chunk,
                           cleanup=not args.no_cleanup, seed=np.arange(args.paths)[part])
    d = res.to_dict()  # blocks until done
    took = time.perf_counter() - t0
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = out / f"walks_{part.start:06d}.npz"
    chains = {f"chain{k}": c for k, c in enumerate(d["chains"])}
    np.savez(name, paths=paths, full_paths=d["full_paths"], pelvis=d["pelvis"], **chains)
    print(
        f"process {jax.process_index()}/{jax.process_count()} (pid {os.getpid()}): paths {part.start}..{part.stop - 1} "
        f"on {len(jax.local_devices())} local device(s), {took:.2f} s with compile, wrote {name}"
    )


if __name__ == "__main__":
    main()
