"""Chain specs: which joints form the five kinematic chains, and conversion between a
:class:`~locojax.io.Motion` and per-chain exponential-map arrays (method.md sections 1-2).

A chain spec is data, one JSON file per skeleton family (shipped ones live in
``locojax/locomotion/specs/``)::

    {
      "name": "cmu_bvh",
      "description": "free text",
      "pelvis": "Hips",                  # drives S1-S3 (its rotation is their input)
      "lower_neck": "Neck",              # drives S4-S5; must be a joint of the trunk chain
      "chains": [                        # exactly these five, in this order (S1..S5)
        {"name": "left_leg",  "joints": ["LeftUpLeg", ...]},
        {"name": "right_leg", "joints": [...]},
        {"name": "trunk",     "joints": [..., "Neck", ..., "Head"]},
        {"name": "left_arm",  "joints": [...]},
        {"name": "right_arm", "joints": [...]}
      ],
      "dropped": ["LHipJoint", ...]      # joints ignored (identity rotation on the way back)
    }

Exp-map vectors follow :mod:`locojax.rotations` (Grassia 1998): ``v = theta * axis``,
radians; sequences are made continuous in time (no 2 pi jumps) with
``make_expmap_continuous``. Chain arrays are time-major ``(time, 3 * joints)``,
joint-major columns ``[j0_x, j0_y, j0_z, j1_x, ...]``.
"""

import importlib.resources
import json
import os
import pathlib

import equinox as eqx
import numpy as np
from jaxtyping import Float

from ..io._motion import Motion, Skeleton


CHAIN_NAMES = ("left_leg", "right_leg", "trunk", "left_arm", "right_arm")
REQUIRED_KEYS = ("name", "pelvis", "lower_neck", "chains", "dropped")
SHIPPED_SPECS = ("cmu_asf", "cmu_bvh", "cmu_motionbuilder")

_HOW_TO = (
    "Write a JSON chain spec with the keys "
    + ", ".join(repr(k) for k in REQUIRED_KEYS)
    + " (optional 'description'): 'pelvis' and 'lower_neck' are joint names, 'chains' is a list of five "
    "{'name': ..., 'joints': [...]} objects named "
    + ", ".join(CHAIN_NAMES)
    + " in that order (the trunk must contain the lower neck and end with the head), 'dropped' lists the "
    "remaining joints; see locojax/locomotion/specs/cmu_bvh.json for an example. Pass it to "
    "'locojax identify --spec spec.json', or load it with "
    "locojax.locomotion.chains.load_chain_spec('path/to/spec.json')."
)


class ChainSpec(eqx.Module):
    """Which joints form the pelvis, the five chains and the lower neck.

    Attributes:
        name: spec name (e.g. ``"cmu_bvh"``).
        pelvis: the pelvis joint (its rotation and position are the root path).
        lower_neck: the trunk joint whose rotation drives the arm chains.
        chains: five ``(chain name, joint names)`` pairs, in the order S1..S5.
        dropped: joints not modelled.
        description: free text.
    """

    name: str = eqx.field(static=True)
    pelvis: str = eqx.field(static=True)
    lower_neck: str = eqx.field(static=True)
    chains: tuple[tuple[str, tuple[str, ...]], ...] = eqx.field(static=True)
    dropped: tuple[str, ...] = eqx.field(static=True)
    description: str = eqx.field(static=True, default="")

    def __check_init__(self):
        names = tuple(c[0] for c in self.chains)
        if names != CHAIN_NAMES:
            raise ValueError(f"ChainSpec {self.name!r}: `chains` must be named {CHAIN_NAMES} in order, got {names}. {_HOW_TO}")
        for cname, joints in self.chains:
            if not joints or not all(isinstance(j, str) for j in joints):
                raise ValueError(f"ChainSpec {self.name!r}: chain {cname!r} needs a non-empty list of joint names.")
        every = [self.pelvis, *self.kept_chain_joints, *self.dropped]
        dup = sorted({j for j in every if every.count(j) > 1})
        if dup:
            raise ValueError(f"ChainSpec {self.name!r}: joints listed more than once (pelvis, chains, dropped): {dup}.")
        if self.lower_neck not in dict(self.chains)["trunk"]:
            raise ValueError(f"ChainSpec {self.name!r}: `lower_neck` {self.lower_neck!r} must be a joint of the trunk chain.")

    @property
    def kept_chain_joints(self) -> tuple[str, ...]:
        return tuple(j for _, joints in self.chains for j in joints)

    @property
    def kept_joints(self) -> tuple[str, ...]:
        """The pelvis and every chain joint (23 on the CMU skeletons)."""
        return (self.pelvis,) + self.kept_chain_joints

    @property
    def lower_neck_columns(self) -> slice:
        """Columns of the trunk chain array that hold the lower-neck exp map."""
        k = dict(self.chains)["trunk"].index(self.lower_neck)
        return slice(3 * k, 3 * k + 3)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "pelvis": self.pelvis,
            "lower_neck": self.lower_neck,
            "chains": [{"name": n, "joints": list(j)} for n, j in self.chains],
            "dropped": list(self.dropped),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "<dict>") -> "ChainSpec":
        if not isinstance(d, dict):
            raise ValueError(f"chain spec {source}: expected a JSON object. {_HOW_TO}")
        missing = [k for k in REQUIRED_KEYS if k not in d]
        if missing:
            raise ValueError(f"chain spec {source}: missing keys {missing}. {_HOW_TO}")
        chains = d["chains"]
        if not isinstance(chains, list) or not all(isinstance(c, dict) and "name" in c and "joints" in c for c in chains):
            raise ValueError(f"chain spec {source}: 'chains' must be a list of {{'name', 'joints'}} objects. {_HOW_TO}")
        for key in ("name", "pelvis", "lower_neck"):
            if not isinstance(d[key], str):
                raise ValueError(f"chain spec {source}: {key!r} must be a string, got {d[key]!r}.")
        if not isinstance(d["dropped"], list):
            raise ValueError(f"chain spec {source}: 'dropped' must be a list of joint names.")
        return cls(
            name=d["name"],
            pelvis=d["pelvis"],
            lower_neck=d["lower_neck"],
            chains=tuple((c["name"], tuple(c["joints"])) for c in chains),
            dropped=tuple(d["dropped"]),
            description=str(d.get("description", "")),
        )

    @classmethod
    def from_json(cls, text: str, *, source: str = "<json>") -> "ChainSpec":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"chain spec {source}: not valid JSON ({e}). {_HOW_TO}") from None
        return cls.from_dict(d, source=source)

    def missing_joints(self, skeleton: Skeleton) -> list[str]:
        have = set(skeleton.names)
        return [j for j in self.kept_joints if j not in have]


def load_chain_spec(name_or_path: "str | os.PathLike") -> ChainSpec:
    """A shipped spec by name (``"cmu_asf"``, ``"cmu_bvh"``, ``"cmu_motionbuilder"``) or a JSON file."""
    name = os.fspath(name_or_path)
    if name in SHIPPED_SPECS:
        text = importlib.resources.files("locojax.locomotion").joinpath("specs", f"{name}.json").read_text()
        return ChainSpec.from_json(text, source=name)
    path = pathlib.Path(name)
    if not path.is_file():
        raise ValueError(
            f"load_chain_spec: {name!r} is neither a shipped spec ({', '.join(SHIPPED_SPECS)}) nor a file. {_HOW_TO}"
        )
    return ChainSpec.from_json(path.read_text(), source=str(path))


def detect_chain_spec(skeleton: Skeleton) -> ChainSpec:
    """The shipped spec that fits ``skeleton``.

    A spec fits exactly when its kept and dropped joints are the skeleton's joints; failing
    that, the single spec whose kept joints all exist (other joints are then ignored).

    Raises:
        ValueError: no (or more than one) shipped spec fits; the message says how to write one.
    """
    specs = [load_chain_spec(n) for n in SHIPPED_SPECS]
    names = set(skeleton.names)
    exact = [s for s in specs if set(s.kept_joints) | set(s.dropped) == names]
    if len(exact) == 1:
        return exact[0]
    loose = [s for s in specs if not s.missing_joints(skeleton)]
    if len(loose) == 1:
        return loose[0]
    if not loose:
        near = min(specs, key=lambda s: len(s.missing_joints(skeleton)))
        raise ValueError(
            f"detect_chain_spec: no shipped chain spec fits this skeleton (joints: {', '.join(skeleton.names)}); "
            f"the nearest, {near.name!r}, lacks {near.missing_joints(skeleton)}. {_HOW_TO}"
        )
    raise ValueError(
        f"detect_chain_spec: several shipped specs fit ({', '.join(s.name for s in loose)}); "
        "pass one explicitly with load_chain_spec(name)."
    )


class ChainData(eqx.Module):
    """A motion as the identification pipeline sees it (all arrays time-major, float64).

    Attributes:
        pelvis_position: ``(time, 3)`` world pelvis position in metres (y up).
        pelvis_rotation: ``(time, 3)`` exp map of the pelvis world rotation.
        chains: five ``(time, 3 * joints)`` exp-map arrays, S1..S5, joint-major columns.
        lower_neck: ``(time, 3)`` exp map of the lower neck (a view of its trunk columns).
        frame_time: seconds between frames.
    """

    pelvis_position: Float[np.ndarray, "time 3"]
    pelvis_rotation: Float[np.ndarray, "time 3"]
    chains: tuple
    lower_neck: Float[np.ndarray, "time 3"]
    frame_time: float = eqx.field(static=True)

    def __check_init__(self):
        t = np.shape(self.pelvis_position)[0]
        shapes = [np.shape(self.pelvis_position), np.shape(self.pelvis_rotation), np.shape(self.lower_neck)]
        if any(s != (t, 3) for s in shapes):
            raise ValueError(f"ChainData: pelvis_position, pelvis_rotation and lower_neck must be (time, 3), got {shapes}.")
        if len(self.chains) != len(CHAIN_NAMES):
            raise ValueError(f"ChainData: `chains` needs {len(CHAIN_NAMES)} arrays ({', '.join(CHAIN_NAMES)}), got {len(self.chains)}.")
        for k, c in enumerate(self.chains):
            s = np.shape(c)
            if len(s) != 2 or s[0] != t or s[1] % 3 or s[1] == 0:
                raise ValueError(f"ChainData: chain {CHAIN_NAMES[k]} must be (time={t}, 3 * joints), got {s}.")

    @property
    def n_frames(self) -> int:
        return int(np.shape(self.pelvis_position)[0])


def _expmap(rot: np.ndarray) -> np.ndarray:
    from .. import rotations as _rot

    return _rot.host.make_expmap_continuous(_rot.host.matrix_to_expmap(np.asarray(rot, np.float64)))


def motion_to_chains(motion: Motion, spec: ChainSpec | None = None) -> ChainData:
    """Per-chain exp-map arrays and the pelvis path of ``motion``.

    Rotation matrix -> unit quaternion -> exp map (method.md section 2), each joint's
    sequence made continuous in time. The pelvis rotation is its world rotation; chain
    joints use their local rotations (``v_parent = R v_child``). ``spec=None`` detects a
    shipped spec.
    """
    sk = motion.skeleton
    spec = detect_chain_spec(sk) if spec is None else spec
    missing = spec.missing_joints(sk)
    if missing:
        raise ValueError(f"motion_to_chains: spec {spec.name!r} names joints the skeleton lacks: {missing}.")
    world_r, world_p = motion.world_transforms()
    pelvis = sk.index(spec.pelvis)
    idx = [sk.index(j) for j in spec.kept_chain_joints]
    local = np.concatenate([world_r[:, pelvis : pelvis + 1], np.asarray(motion.rotations, dtype=np.float64)[:, idx]], axis=1)
    v = _expmap(local)  # (T, 1 + chain joints, 3), continuous per joint
    t = motion.n_frames
    chains, k = [], 1
    for _, joints in spec.chains:
        chains.append(np.ascontiguousarray(v[:, k : k + len(joints)]).reshape(t, 3 * len(joints)))
        k += len(joints)
    chains = tuple(chains)
    return ChainData(
        pelvis_position=world_p[:, pelvis] * sk.metres_per_unit,
        pelvis_rotation=np.ascontiguousarray(v[:, 0]),
        chains=chains,
        lower_neck=chains[CHAIN_NAMES.index("trunk")][:, spec.lower_neck_columns],
        frame_time=motion.frame_time,
    )


def chains_to_motion(data: ChainData, spec: ChainSpec, skeleton: Skeleton) -> Motion:
    """The inverse of :func:`motion_to_chains` on ``skeleton`` (possibly another person's).

    Dropped joints and any joint outside the spec get the identity rotation and their rest
    offsets; the root is placed so the pelvis follows ``data.pelvis_position`` (metres,
    converted to ``skeleton`` units).
    """
    from .. import rotations as _rot

    missing = spec.missing_joints(skeleton)
    if missing:
        raise ValueError(f"chains_to_motion: `skeleton` lacks joints of spec {spec.name!r}: {missing}.")
    for (cname, joints), c in zip(spec.chains, data.chains):
        if np.shape(c)[1] != 3 * len(joints):
            raise ValueError(
                f"chains_to_motion: chain {cname!r} has {np.shape(c)[1]} columns, spec {spec.name!r} needs {3 * len(joints)}."
            )
    t, n_j = data.n_frames, skeleton.n_joints
    v = np.concatenate([np.asarray(data.pelvis_rotation)[:, None]] + [np.asarray(c).reshape(t, -1, 3) for c in data.chains], axis=1)
    mats = _rot.host.expmap_to_matrix(np.asarray(v, np.float64))
    rotations = np.broadcast_to(np.eye(3), (t, n_j, 3, 3)).copy()
    pelvis = skeleton.index(spec.pelvis)
    rotations[:, pelvis] = mats[:, 0]  # ancestors of the pelvis stay identity: local = world
    for k, j in enumerate(spec.kept_chain_joints, start=1):
        rotations[:, skeleton.index(j)] = mats[:, k]
    translations = np.broadcast_to(np.asarray(skeleton.offsets, dtype=np.float64), (t, n_j, 3)).copy()
    above = np.zeros(3)  # rest offset from the root to the pelvis (identity rotations between)
    j = pelvis
    while j > 0:
        above += skeleton.offsets[j]
        j = skeleton.parents[j]
    translations[:, 0] = np.asarray(data.pelvis_position) / skeleton.metres_per_unit - above
    return Motion(skeleton, data.frame_time, rotations, translations)
