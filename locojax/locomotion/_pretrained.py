"""The model shipped with locojax."""

from ._model import LocomotionModel

PRETRAINED_FILE = "cmu07_walk.model"


def load_pretrained() -> LocomotionModel:
    """The model shipped with locojax: the default preset identified from CMU subject 07's
    six walks (07_01 07_02 07_03 07_06 07_07 07_08). Regenerate it with::

        locojax identify ../shared/data/cmu/07/*.amc --asf ../shared/data/cmu/07/07.asf \\
            --out locojax/data/cmu07_walk.model

    The data used in this project was obtained from mocap.cs.cmu.edu. The database was
    created with funding from NSF EIA-0196217.
    """
    import importlib.resources

    with importlib.resources.as_file(importlib.resources.files("locojax").joinpath("data", PRETRAINED_FILE)) as p:
        return LocomotionModel.load(p)
