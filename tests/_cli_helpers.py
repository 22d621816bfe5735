"""Helpers shared by the command-line tests."""

import numpy as np


def one_error_line(result) -> str:
    """The single ``locojax: error: ...`` line a failed command prints (no traceback)."""
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("locojax: error: ")
    assert "Traceback" not in result.output
    return lines[0]


def motion_along(path, fps):
    """A two-joint stand-in Motion whose root follows ``path`` (metres, one unit per metre)."""
    from locojax.io import Motion, Skeleton

    skel = Skeleton(
        names=("Hips", "Spine"),
        parents=(-1, 0),
        offsets=np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]]),
        channels=(("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),
                  ("Zrotation", "Yrotation", "Xrotation")),
        end_sites={1: np.array([0.0, 0.3, 0.0])},
        metres_per_unit=1.0,
    )
    n = path.shape[0]
    tr = np.zeros((n, 2, 3))
    tr[:, 0], tr[:, 1] = path, [0.0, 0.5, 0.0]
    return Motion(skel, 1.0 / fps, np.broadcast_to(np.eye(3), (n, 2, 3, 3)).copy(), tr)
