"""Identification settings of a locomotion model: `Preset` and the shipped presets."""

import dataclasses

CHAIN_NAMES = ("S1", "S2", "S3", "S4", "S5")


@dataclasses.dataclass(frozen=True)
class Preset:
    """Identification settings of a locomotion model.

    Attributes:
        name: ``"gait"``, ``"heading"``, ``"paper"`` (or your own).
        pelvis_frame: ``"absolute"`` (the paper) or ``"heading"`` (pelvis rotations
            relative to the path heading).
        orders: model orders of PS and S1..S5 (the paper: 10, 10, 15, 15, 10, 10; its
            oscillation model is the gait generator of ``_gait.py``, whose order is
            ``2 * harmonics``).
        horizons: PO-MOESP block rows for the same six models.
        phase_inputs: per chain S1..S5, whether it is also driven by the path features
            (the stride harmonics [cos k phi, sin k phi], k = 1..harmonics, and with
            ``speed_inputs`` and ``turn_inputs`` the speed and turning features, see
            ``_features.path_features``), computable from any path.
        pelvis_inputs: per chain S1..S5, whether it is driven by the PS output (S1..S3;
            the pelvis rotation) or the lower-neck output of S3 (S4, S5), as in the paper.
        harmonics: number of stride harmonics in the phase features.
        speed_inputs: add the speed and the speed-modulated harmonics to the path
            features (heading frame only).
        turn_inputs: add the lateral acceleration to the path features (heading frame
            only); ``None`` (the default, and what a value equal to ``speed_inputs`` is
            stored as) follows ``speed_inputs``. `turning` is the resolved flag.
        stable: enforce spectral radius <= ``max_radius`` on PS and S1..S5.
        max_radius: the stability bound.
    """

    name: str
    pelvis_frame: str
    orders: tuple[int, ...]
    horizons: tuple[int, ...]
    phase_inputs: tuple[bool, ...]
    pelvis_inputs: tuple[bool, ...] = (True,) * 5
    harmonics: int = 3
    speed_inputs: bool = False
    turn_inputs: bool | None = None
    stable: bool = True
    max_radius: float = 0.999

    def __post_init__(self):
        if self.turn_inputs == self.speed_inputs:
            object.__setattr__(self, "turn_inputs", None)  # one form per setting; older files have none
        if self.pelvis_frame not in ("absolute", "heading"):
            raise ValueError(f"Preset.pelvis_frame must be 'absolute' or 'heading', got {self.pelvis_frame!r}")
        if len(self.phase_inputs) != 5:
            raise ValueError("Preset.phase_inputs needs 5 entries, one per chain S1..S5")
        if self.pelvis_frame == "absolute" and any(self.phase_inputs):
            raise ValueError("Preset: phase inputs need pelvis_frame='heading'")
        if not all(p or f for p, f in zip(self.pelvis_inputs, self.phase_inputs)):
            raise ValueError("Preset: every chain needs pelvis/neck inputs, phase inputs or both")
        if self.harmonics < 1:
            raise ValueError(f"Preset.harmonics must be >= 1, got {self.harmonics}")
        if (self.speed_inputs or self.turning) and self.pelvis_frame == "absolute":
            raise ValueError("Preset: speed_inputs and turn_inputs need pelvis_frame='heading'")
        if len(self.orders) != 6 or len(self.horizons) != 6:
            raise ValueError("Preset.orders and Preset.horizons need 6 entries: PS, S1..S5")
        for n, s in zip(self.orders, self.horizons):
            if not 1 <= n < s:
                raise ValueError(f"Preset: each order must satisfy 1 <= order < horizon, got {n} and {s}")

    @property
    def turning(self) -> bool:
        """Whether the path features hold the lateral acceleration."""
        return self.speed_inputs if self.turn_inputs is None else self.turn_inputs

    @property
    def n_features(self) -> int:
        """Number of path-feature columns (``_features.path_features``)."""
        if self.pelvis_frame == "absolute":
            return 0
        speed = 2 * self.harmonics + 1 if self.speed_inputs else 0
        return 2 * self.harmonics + speed + (1 if self.turning else 0)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["turn_inputs"] is None:
            del d["turn_inputs"]  # as files written before it existed, which older readers load
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Preset":
        d = dict(d)
        for key in ("orders", "horizons", "phase_inputs", "pelvis_inputs"):
            d[key] = tuple(d[key])
        return cls(**d)


PRESETS = {
    # The paper's literal setup (section 6): absolute pelvis rotations, its orders.
    "paper": Preset(
        name="paper",
        pelvis_frame="absolute",
        orders=(10, 10, 15, 15, 10, 10),
        horizons=(20, 20, 20, 20, 20, 20),
        phase_inputs=(False,) * 5,
    ),
    # Heading-relative pelvis, stride-phase inputs. Orders and horizons chosen by
    # leave-one-out over subject 07 (benchmarks/locomotion.py), so the reported held-out
    # score is mildly optimistic (the selection saw the same folds): trunk order 2 gave
    # 74.7 % mean VAF, against 73.8 % with 3, 73.5 % with 6 and 66.2 % with 10; other
    # chains' orders 4..8 and 2-4 harmonics moved the mean by at most 2 points; driving
    # the legs and trunk with the PS output as well dropped it to 60 %.
    "heading": Preset(
        name="heading",
        pelvis_frame="heading",
        orders=(6, 6, 6, 2, 8, 8),
        horizons=(10, 10, 10, 6, 15, 15),
        phase_inputs=(True,) * 5,
        pelvis_inputs=(False, False, False, True, True),
    ),
}
# The heading preset plus speed and turning inputs. The stability bound is tighter: with
# rho <= 0.999 a chain keeps near-integrator modes (time constant ~8 s) that summed the
# sustained lateral acceleration of an unseen turn into a drift (held-out VAF down to
# -1300 % on a fast veer of subject 16); rho <= 0.99 (0.8 s) gave 46 and 42 % on the two
# held-out 90-degree turns where 0.999 gave -154 and 33 %.
PRESETS["gait"] = dataclasses.replace(PRESETS["heading"], name="gait", speed_inputs=True, max_radius=0.99)
DEFAULT_PRESET = "gait"
