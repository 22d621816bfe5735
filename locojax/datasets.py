"""Where the CMU walking trials are found (they are never shipped or downloaded).

locojax reads the CMU motion-capture trials from a directory on disk: the one named by
``$LOCOJAX_CMU_DATA``, else ``../shared/data/cmu`` relative to the current directory or
to the source checkout. What the package ships (the pretrained model, chain specs) is
derived work; the acknowledgement below goes wherever the data or results from it appear.
"""

import os
import pathlib

CMU_ACKNOWLEDGEMENT = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. "
    "The database was created with funding from NSF EIA-0196217."
)

#: Subject 07 walking trials (AMC, with 07.asf): straight, at one speed.
SUBJECT_07_TRIALS = ("07_01", "07_02", "07_03", "07_06", "07_07", "07_08")
#: Subject 16 trials (AMC, with 16.asf), the training set of the pretrained model: straight
#: walks at 0.7-1.7 m/s, veers and 90-degree turns; the last one (16_47, straight at
#: 1.3 m/s) is the demo's held-out trial.
SUBJECT_16_TRIALS = (
    "16_11", "16_13", "16_15", "16_16", "16_17", "16_19", "16_21", "16_23",
    "16_26", "16_27", "16_30", "16_31", "16_32", "16_33", "16_47",
)


def cmu_data_dir(explicit: "str | os.PathLike[str] | None" = None) -> pathlib.Path | None:
    """The CMU data directory, or None when it is not available.

    ``explicit`` (e.g. a ``--data`` option) wins and must exist; then ``$LOCOJAX_CMU_DATA``;
    then ``../shared/data/cmu`` beside the current directory and beside the source tree.
    """
    if explicit is not None:
        path = pathlib.Path(explicit)
        if not (path / "16").is_dir():
            raise FileNotFoundError(2, "no CMU data here (expected a '16' folder with 16.asf and AMC trials)", str(path))
        return path
    candidates = []
    if os.environ.get("LOCOJAX_CMU_DATA"):
        candidates.append(pathlib.Path(os.environ["LOCOJAX_CMU_DATA"]))
    candidates.append(pathlib.Path.cwd().parent / "shared" / "data" / "cmu")
    candidates.append(pathlib.Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu")
    for path in candidates:
        if (path / "16" / "16.asf").is_file():
            return path
    return None


def subject_07(data_dir: "str | os.PathLike[str]", trials=SUBJECT_07_TRIALS):
    """(asf_path, [amc paths]) of subject 07's walks in ``data_dir``."""
    root = pathlib.Path(data_dir) / "07"
    return root / "07.asf", [root / f"{t}.amc" for t in trials]


def subject_16(data_dir: "str | os.PathLike[str]", trials=SUBJECT_16_TRIALS):
    """(asf_path, [amc paths]) of subject 16's trials in ``data_dir``."""
    root = pathlib.Path(data_dir) / "16"
    return root / "16.asf", [root / f"{t}.amc" for t in trials]
