"""Regenerate docs/viewer.png, the README's picture: a frame of the walk viewer.

A walk synthesised by the pretrained model along the demo path beside CMU 07_01 as
recorded (when the CMU data are found), screenshotted in headless Chromium:

    python docs/make_viewer_picture.py [--data DIR] [--out docs/viewer.png]

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import pathlib
import sys
import tempfile

from PIL import Image

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from _chromium import Browser, find_browser

from locojax import io
from locojax.datasets import cmu_data_dir
from locojax.locomotion import load_pretrained, path_from_spec, synthesize
from locojax.viewer import write_html


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="CMU data directory (for bvh/07_01.bvh)")
    ap.add_argument("--out", default=str(REPO / "docs" / "viewer.png"))
    ap.add_argument("--time", type=float, default=1.6, help="seconds into the walks")
    args = ap.parse_args(argv)
    model = load_pretrained()
    path = path_from_spec("line 3; arc 1.5 90; line 2", speed=float(model.walking_speed), fps=model.fps,
                          height=float(model.pelvis_height))
    motions, labels, paths = [synthesize(model, path)], ["synthesised"], [path]
    data = cmu_data_dir(args.data)
    if data is not None and (data / "bvh" / "07_01.bvh").is_file():
        motions.insert(0, io.read_bvh(data / "bvh" / "07_01.bvh"))
        labels.insert(0, "recorded 07_01")
        paths.insert(0, None)
    exe = find_browser()
    if exe is None:
        sys.exit("no Chromium found: install Debian's 'chromium' package or set LOCOJAX_CHROMIUM")
    with tempfile.TemporaryDirectory() as tmp:
        page = write_html(motions, pathlib.Path(tmp) / "walks.html", labels, paths=paths)
        browser = Browser(exe, width=900, height=520)
        try:
            browser.open(pathlib.Path(page).as_uri())
            browser.evaluate(f"locojaxViewer.pause(); locojaxViewer.setTime({args.time});"
                             "locojaxViewer.setCamera({pitch: 0.28, distance: 4.3}); 0")
            shot = Image.fromarray(browser.screenshot())
        finally:
            browser.close()
    # 128 colours: the picture is flat colours and thin lines, and stays small.
    shot.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(args.out, optimize=True)
    print(f"wrote {args.out} ({pathlib.Path(args.out).stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
