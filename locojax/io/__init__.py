"""Motion capture in and out: BVH and ASF/AMC readers, a BVH writer, skeleton kinematics.

- :func:`read_bvh`, :func:`write_bvh`, :func:`read_amc` (with :func:`read_asf`) give and
  take a :class:`Motion`: a :class:`Skeleton` plus per-frame local rotation matrices
  (``v_parent = R v_child``) and local translations, in file units, y up.
- ``Motion.positions()`` is forward kinematics, ``(frames, joints, 3)``.
- Bad files raise :class:`MocapFormatError` (a ``ValueError``) naming file, line and problem.

Parsing is plain numpy; the Euler-angle maths is :mod:`locojax.rotations` (JAX), called
once per rotation order on padded batches so it compiles once per size class.
"""

from ._bvh import infer_metres_per_unit as infer_metres_per_unit
from ._bvh import read_bvh as read_bvh
from ._bvh import write_bvh as write_bvh
from ._errors import MocapFormatError as MocapFormatError
from ._motion import Motion as Motion
from ._motion import Skeleton as Skeleton
from ._asf_amc import read_amc as read_amc
from ._asf_amc import read_asf as read_asf
