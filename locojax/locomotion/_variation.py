r"""Stride-to-stride variation of the pelvis zig-zag: a seeded stationary process.

The gait generator's zig-zag is periodic in the stride phase, so a synthesised walk
repeats one stride exactly; recorded walks do not. On subject 16's straight walks the
zig-zag left after six stride harmonics has a std of 3-6 mm per axis, most of its power
above 0.7 Hz (``benchmarks/zigzag_variation.py``). That part is modelled as three
independent stationary autoregressive processes (forward, left, up; heading frame, m),

    v_t = sum_{j=1..p} a_j v_{t-j} + s e_t,

fitted by Yule-Walker to the training trials' residual zig-zag (the recorded one less
the model's, high-passed at `HIGH_PASS_HZ`) on their straight frames (turn rate below
``_metrics.STRAIGHT_RATE``): in turns the residual also holds the model's own error on
the turn, which is not stride-to-stride variation. An all-pole model cannot reproduce
the high-pass's zero at 0 Hz: the shipped model's put 15-37 % of their power below
0.7 Hz (the sideways one peaked at 0 Hz), a slow wander of the pelvis path that the
fitted data do not have. So the processes pass through a second-order Butterworth
high-pass at the same cut-off, with the innovations scaled so that each keeps the fitted
variance (below 0.7 Hz then 2.7-8.3 % of the power, below 0.3 Hz 0.1-0.2 %). The result is added to the zig-zag of an
artificial path.

The innovations e_t are uniform with unit variance, drawn by a counter-based hash of
(seed, index): the same bits in NumPy and in JAX, so `synthesize` and `synthesize_batch`
give the same walk for one seed, and a longer path with the same seed starts with the
same variation. A filtered sum of many innovations is close to Gaussian whatever their
law. The process starts in its stationary distribution (a square root of the
stationary covariance times unit-variance draws), so the first frame varies as much as
the last. In JAX it rolls out as one linear system of the three axes (``simulate``,
lifted).
"""

import dataclasses
import functools
import math

import numpy as np

from .._statespace import StateSpace, simulate
from .._xp import namespace as _xp
from ._block import simulate_host

#: Order of each axis's autoregressive process.
AR_ORDER = 8
#: High-pass cut-off (Hz) of the residual zig-zag the processes are fitted to: below it
#: lies the main path's own wander, which the path, not the gait, decides.
HIGH_PASS_HZ = 0.7
#: Fewest straight frames that fit a process; with fewer the model has no variation.
MIN_FRAMES = 240


@dataclasses.dataclass(frozen=True)
class Variation:
    """Three stationary AR(p) processes: ``ar[c]`` the coefficients a_1..a_p of axis c
    (forward, left, up), ``std[c]`` its innovation std (m), and ``high_pass`` the cut-off
    of the high-pass they pass through (cycles per frame: `HIGH_PASS_HZ` over the frame
    rate)."""

    ar: tuple[tuple[float, ...], ...]
    std: tuple[float, ...]
    high_pass: float

    def __post_init__(self):
        if len(self.ar) != 3 or len(self.std) != 3 or len({len(a) for a in self.ar}) != 1:
            raise ValueError("Variation: three axes with one AR order")
        A = _companion(np.asarray(self.ar, np.float64))
        if not np.all(np.isfinite(A)) or np.max(np.abs(np.linalg.eigvals(A)), initial=0.0) >= 1.0:
            raise ValueError("Variation: the AR processes must be stationary (roots inside the unit circle)")
        if not all(math.isfinite(s) and s >= 0 for s in self.std):
            raise ValueError(f"Variation: innovation stds must be finite and >= 0, got {self.std}")
        if not (math.isfinite(self.high_pass) and 0 < self.high_pass < 0.5):
            raise ValueError(f"Variation: high_pass must lie in (0, 0.5) cycles per frame, got {self.high_pass}")

    @property
    def order(self) -> int:
        return len(self.ar[0])

    def stationary_std(self) -> np.ndarray:
        """(3,) std (m) of each axis's output: that of its AR process."""
        A, B, C, D, L = self.system()
        return np.sqrt(np.diag(C @ (L @ L.T) @ C.T + D @ D.T))

    def system(self):
        """(A, B, C, D, L) in float64: x_{t+1} = A x_t + B e_t, v_t = C x_t + D e_t, with
        the state x_t = [AR state [v_{t-1} .. v_{t-p}] per axis; high-pass state, two
        per axis], and L a square root (L L^T = P) of the stationary covariance P of x."""
        return _system(self.ar, self.std, self.high_pass)

    def to_dict(self) -> dict:
        return {"ar": [list(a) for a in self.ar], "std": list(self.std), "high_pass": self.high_pass}

    @classmethod
    def from_dict(cls, d: dict) -> "Variation":
        return cls(
            ar=tuple(tuple(float(x) for x in a) for a in d["ar"]),
            std=tuple(float(x) for x in d["std"]),
            high_pass=float(d["high_pass"]),
        )


def butter2_high_pass(cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the second-order Butterworth high-pass at ``cutoff`` cycles per frame
    (bilinear transform, as ``scipy.signal.butter(2, cutoff, "high", fs=1)``), NumPy only."""
    k = math.tan(math.pi * cutoff)
    n = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    return np.array([n, -2.0 * n, n]), np.array([1.0, 2.0 * (k * k - 1.0) * n, (1.0 - math.sqrt(2.0) * k + k * k) * n])


def _companion(ar: np.ndarray) -> np.ndarray:
    p = ar.shape[1]
    A = np.zeros((3 * p, 3 * p))
    for c in range(3):
        s = slice(c * p, (c + 1) * p)
        A[c * p, s] = ar[c]
        A[c * p + 1 : (c + 1) * p, c * p : (c + 1) * p - 1] = np.eye(p - 1)
    return A


def _stationary_covariance(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P = A P A^T + Q for rho(A) < 1: sum_k A^k Q A^kT by doubling (Smith's method),
    NumPy only (SciPy's solver would load scipy.linalg, a tenth of a second, on the
    command line's first walk)."""
    P, M = Q.copy(), A.copy()
    for _ in range(64):  # the part left out is rho^(2^k)
        P = P + M @ P @ M.T
        M = M @ M
        if not np.abs(M).max() > 1e-30:
            break
    return P


@functools.lru_cache(maxsize=16)
def _system(ar: tuple, std: tuple, high_pass: float):
    a = np.asarray(ar, np.float64)
    p = a.shape[1]
    # the AR processes: x+ = A x + B e, v = C x + D e
    A = _companion(a)
    B, C, D = np.zeros((3 * p, 3)), np.zeros((3, 3 * p)), np.diag(np.asarray(std, np.float64))
    for c in range(3):
        B[c * p, c] = std[c]
        C[c, c * p : (c + 1) * p] = a[c]
    var = np.diag(C @ _stationary_covariance(A, B @ B.T) @ C.T + D @ D.T)
    # the high-pass of each axis, transposed direct form II: y = b0 v + s1,
    # s1+ = (b1 - a1 b0) v - a1 s1 + s2, s2+ = (b2 - a2 b0) v - a2 s1
    b, f = butter2_high_pass(high_pass)
    Ah, Bh = np.array([[-f[1], 1.0], [-f[2], 0.0]]), np.array([b[1] - f[1] * b[0], b[2] - f[2] * b[0]])
    Ahs, Bhs, Chs = np.kron(np.eye(3), Ah), np.kron(np.eye(3), Bh[:, None]), np.kron(np.eye(3), [[1.0, 0.0]])
    # in series: [AR state; high-pass state]
    A2 = np.block([[A, np.zeros((3 * p, 6))], [Bhs @ C, Ahs]])
    B2, C2, D2 = np.concatenate([B, Bhs @ D]), np.concatenate([b[0] * C, Chs], axis=1), b[0] * D
    # innovations scaled so that each axis keeps its AR variance, the fitted one
    out = np.diag(C2 @ _stationary_covariance(A2, B2 @ B2.T) @ C2.T + D2 @ D2.T)
    scale = np.sqrt(np.divide(var, out, out=np.zeros(3), where=out > 0))
    B2, D2 = B2 * scale[None, :], D2 * scale[None, :]
    P = _stationary_covariance(A2, B2 @ B2.T)
    # P is positive semi-definite (singular for a zero std): the eigen-square-root
    w, V = np.linalg.eigh((P + P.T) / 2)
    L = V * np.sqrt(np.maximum(w, 0.0))[None, :]
    return A2, B2, C2, D2, L


def fit_variation(residuals, turns, fps: float, straight_rate: float) -> Variation | None:
    """Yule-Walker fit of the three processes to residual zig-zags (one (T, 3) array per
    trial, m) on the runs of frames whose turn rate (rad/s) stays below
    ``straight_rate``; None with fewer than `MIN_FRAMES` such frames."""
    import scipy.linalg
    import scipy.signal

    p = AR_ORDER
    sos = scipy.signal.butter(4, HIGH_PASS_HZ, btype="high", fs=fps, output="sos")
    ac, n = np.zeros((3, p + 1)), 0
    for r, turn in zip(residuals, turns):
        r = np.asarray(r, np.float64)
        if len(r) <= 3 * 4 * 2:  # sosfiltfilt's pad length for a 4th-order filter
            continue
        r = scipy.signal.sosfiltfilt(sos, r, axis=0)
        keep = np.abs(np.asarray(turn)) < straight_rate
        edges = np.flatnonzero(np.diff(np.r_[0, keep.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            seg = r[a:b]
            if len(seg) <= 2 * p:
                continue
            n += len(seg)
            for c in range(3):
                ac[c] += [np.dot(seg[: len(seg) - k, c], seg[k:, c]) for k in range(p + 1)]
    if n < MIN_FRAMES or not np.all(ac[:, 0] > 0):
        return None
    ac /= n
    coef = np.stack([scipy.linalg.solve_toeplitz(ac[c, :p], ac[c, 1:]) for c in range(3)])
    innov = np.sqrt(np.maximum(ac[:, 0] - np.sum(coef * ac[:, 1:], axis=1), 0.0))
    return Variation(
        ar=tuple(tuple(float(x) for x in a) for a in coef),
        std=tuple(float(s) for s in innov),
        high_pass=HIGH_PASS_HZ / fps,
    )


# lowbias32 (C. Wellons' integer hash search): a bijection of uint32 with low bias.
_M1, _M2, _GOLDEN = 0x7FEB352D, 0x846CA68B, 0x9E3779B1


def _hash(x):
    xp = _xp(x)
    u = lambda c: xp.asarray(c, dtype=xp.uint32)
    x = x ^ (x >> u(16))
    x = x * u(_M1)
    x = x ^ (x >> u(15))
    x = x * u(_M2)
    return x ^ (x >> u(16))


def random_bits(seed, count: int, xp):
    """``count`` hashed uint32 words for ``seed`` (an int in [0, 2^32), or a traced
    uint32): the same bits in NumPy and JAX, word k a function of (seed, k) alone."""
    u32 = lambda c: xp.asarray(c, dtype=xp.uint32)
    key = _hash(xp.reshape(u32(seed), (1,)))  # arrays, never scalars: NumPy wraps arrays silently
    return _hash(xp.arange(count, dtype=xp.uint32) * u32(_GOLDEN) + key)


def uniforms(seed, count: int, xp, dtype):
    """``count`` unit-variance uniform draws in (-sqrt 3, sqrt 3) from the top 24 bits of
    `random_bits` (exact in float32 and float64; NumPy and JAX agree to rounding)."""
    top = random_bits(seed, count, xp) >> xp.asarray(8, dtype=xp.uint32)
    u = top.astype(dtype) * (1.0 / 2**24) + 0.5 / 2**24  # in (0, 1), symmetric about 1/2
    return (u - 0.5) * math.sqrt(12.0)


def check_seed(name: str, seed):
    """``seed`` as an int in [0, 2^32), or None (no variation)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**32:
        raise ValueError(f"{name}: seed must be None or an int in [0, 2**32), got {seed!r}")
    return int(seed)


def sample(variation: Variation, seed, frames: int, xp, dtype):
    """(frames, 3) of the variation for ``seed`` (m), the companion system rolled out from
    its stationary draw: in NumPy for ``xp`` numpy (float64, `simulate_host`), else in JAX
    (traceable, ``seed`` may be traced; ``simulate``, lifted)."""
    A, B, C, D, L = variation.system()
    q = A.shape[0]
    u = uniforms(seed, q + 3 * frames, xp, dtype)
    e = u[q:].reshape(frames, 3)
    if xp is np:
        return simulate_host(StateSpace(A, B, C, D), e, L @ u[:q])
    sys = StateSpace(*(xp.asarray(M, dtype) for M in (A, B, C, D)))
    # 8 steps a scan step: 64 ten-second paths in 0.61 ms against 0.88 at 4 (float32, one
    # core; one-off), where the cascade's wider system is fastest at 4
    return simulate(sys, e, xp.asarray(L, dtype) @ u[:q], block=8)
