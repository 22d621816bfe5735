"""The model shipped with locojax."""

from ._model import LocomotionModel

PRETRAINED_FILE = "cmu_walk.model"


def load_pretrained() -> LocomotionModel:
    """The model shipped with locojax: the default preset identified from CMU subject 16's
    fifteen trials (straight walks at 0.7-1.7 m/s, veers and turns; see the data README),
    with the subject's straight-walk lateral tilt removed (``upright=True``; recorded in
    ``model.upright``), so that at every speed it walks straight upright and leans alike
    into left and right turns. Regenerate it with::

        locojax identify ../shared/data/cmu/16/*.amc --asf ../shared/data/cmu/16/16.asf \\
            --upright --out locojax/data/cmu_walk.model

    The data used in this project was obtained from mocap.cs.cmu.edu. The database was
    created with funding from NSF EIA-0196217.
    """
    import importlib.resources

    with importlib.resources.as_file(importlib.resources.files("locojax").joinpath("data", PRETRAINED_FILE)) as p:
        return LocomotionModel.load(p)
