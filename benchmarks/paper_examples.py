"""The paper's two experiments (method.md section 6), with the pretrained model.

1. An artificial path, a straight line followed by an arc of a circle, drives the
   whole model (the oscillator adds the pelvis zig-zag).
2. The real pelvis path of another character (CMU 16_15, with 16.asf), rescaled so its
   pelvis height matches the model's, drives the model (no zig-zag added: the real path
   has its own).

Each writes a BVH and an animated GIF and prints path error, foot skate and timing:

    python benchmarks/paper_examples.py [--data DIR] [--out-dir paper_examples] [--no-gif]

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import pathlib
import sys
import time

import numpy as np

from locojax import io
from locojax.datasets import CMU_ACKNOWLEDGEMENT, cmu_data_dir
from locojax.locomotion import (
    foot_skate,
    load_pretrained,
    path_error,
    path_from_spec,
    path_length,
    real_path_from_motion,
    synthesize,
)


def run(name, model, path, real, out_dir, gif):
    t0 = time.perf_counter()
    motion = synthesize(model, path, real=real)
    seconds = time.perf_counter() - t0
    root = motion.root_positions * motion.skeleton.metres_per_unit
    io.write_bvh(out_dir / f"{name}.bvh", motion)
    if gif:
        from locojax.plotting import animate_motion

        animate_motion(motion, path=path, out=out_dir / f"{name}.gif")
    err = path_error(root, path)
    print(
        f"| {name} | {path_length(path):.2f} | {motion.n_frames} | {err:.3f} ({100 * err / path_length(path):.2f} %) "
        f"| {100 * foot_skate(motion):.1f} % | {seconds:.2f} |"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="CMU data directory (for 16_15)")
    ap.add_argument("--out-dir", default="paper_examples")
    ap.add_argument("--no-gif", action="store_true")
    args = ap.parse_args(argv)
    out_dir = pathlib.Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = load_pretrained()
    height, speed = float(model.pelvis_height), float(model.walking_speed)
    print(f"# pretrained model: preset {model.preset.name}, pelvis height {height:.3f} m, speed {speed:.2f} m/s")
    print("| example | path length m | frames | path error m | foot skate | synthesis s (incl. compile) |")
    print("|---|---|---|---|---|---|")
    line_arc = path_from_spec("line 3; arc 1.5 90", speed=speed, fps=model.fps, height=height)
    run("example1_line_arc", model, line_arc, False, out_dir, not args.no_gif)
    data = cmu_data_dir(args.data)
    if data is None:
        sys.exit("example 2 needs the CMU data (16/16_15.amc, 16/16.asf): pass --data or set LOCOJAX_CMU_DATA")
    other = io.read_amc(data / "16" / "16_15.amc", data / "16" / "16.asf")
    real = real_path_from_motion(other, target_height=height)
    run("example2_real_path_16_15", model, real, True, out_dir, not args.no_gif)
    print(f"# scale applied to 16_15's path: {height / np.mean(other.root_positions[:, 1] * other.skeleton.metres_per_unit):.3f}")
    print(f"# wrote BVH{' and GIF' if not args.no_gif else ''} files to {out_dir}/")
    print(f"# {CMU_ACKNOWLEDGEMENT}")


if __name__ == "__main__":
    main()
