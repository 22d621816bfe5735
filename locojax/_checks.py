"""Named checks of user input, one per property, shared by every public entry point.

Each check raises a ValueError that starts with the calling function's name and names the
argument, what it must be and what it was. Traced values (under ``jax.jit``) skip the
value checks (finiteness); shapes are static and always checked.
"""

import warnings
from collections.abc import Sequence

import jax
import numpy as np


def is_traced(*arrays) -> bool:
    return any(isinstance(a, jax.core.Tracer) for a in arrays)


def experiment_lists(func: str, u, y) -> tuple[list, list, bool]:
    """(u, y) as two equal-length lists of experiments, and whether they came as sequences."""
    multi_u = isinstance(u, Sequence) and not isinstance(u, str)
    multi_y = isinstance(y, Sequence) and not isinstance(y, str)
    if multi_u != multi_y:
        raise ValueError(
            f"{func}: u and y must both be arrays (one experiment) or both be sequences of "
            f"arrays (one per experiment); got u as {type(u).__name__} and y as {type(y).__name__}"
        )
    us = list(u) if multi_u else [u]
    ys = list(y) if multi_y else [y]
    if len(us) == 0:
        raise ValueError(f"{func}: u and y must contain at least one experiment")
    if len(us) != len(ys):
        raise ValueError(f"{func}: u has {len(us)} experiments but y has {len(ys)}; pass one (u, y) pair per experiment")
    return us, ys, multi_u


def signal(func: str, name: str, x, channels: int | None = None, what: str = "channels", hint: str = "") -> None:
    """``x`` is a (time, channels) array, with ``channels`` columns when given."""
    width = "channels" if channels is None else str(channels)
    if x.ndim != 2 or (channels is not None and x.shape[1] != channels):
        label = f"(time, {width})" if channels is not None else f"2-D (time, {what})"
        raise ValueError(f"{func}: {name} must have shape {label}{hint}, got shape {tuple(x.shape)}")


def same_length(func: str, name_a: str, a, name_b: str, b) -> None:
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{func}: {name_a} has {a.shape[0]} samples but {name_b} has {b.shape[0]}; they must match")


def same_channels(func: str, name: str, x, reference, k: int) -> None:
    """Experiment ``k``'s ``name`` has the channels of experiment 0's."""
    if x.shape[1] != reference.shape[1]:
        raise ValueError(
            f"{func}: {name}[{k}] has {x.shape[1]} channels but {name}[0] has {reference.shape[1]}; "
            f"all experiments need the same {'inputs' if name == 'u' else 'outputs'}"
        )


def finite(func: str, name: str, x, hint: str = "clean or interpolate the data first") -> None:
    """No NaN or inf in a concrete ``x`` (traced values pass: use eqx.error_if there)."""
    if not is_traced(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{func}: {name} contains NaN or inf; {hint}")


def path(func: str, x, name: str = "path", min_samples: int = 4) -> np.ndarray:
    """A (time, 3) float64 array of finite pelvis positions with at least ``min_samples`` rows."""
    p = np.asarray(x, np.float64)
    prefix = f"{func}: " if func else ""
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{prefix}{name} must be a (time, 3) array of pelvis positions in metres, got shape {p.shape}")
    if p.shape[0] < min_samples:
        raise ValueError(f"{prefix}{name} needs at least {min_samples} samples, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{prefix}{name} contains NaN or inf")
    return p


def warn_constant_outputs(ys, what: str = "po_moesp") -> list[int]:
    """Warn about output channels that are constant and non-zero over all experiments.

    A constant offset is no dynamic response, yet subspace identification explains it as
    one: it takes a state (a pole at 1) of the chosen order, and the other channels get a
    worse fit (a random 4-state, 1-input, 2-output system, 2000 samples, order 4, horizon
    10: relative Markov-parameter error of the two real channels 2e-15 alone, 1.6 % with
    a third channel constant at 3). Subtracting each channel's mean removes it. Returns the
    offending channel indices (empty if none). ``ys``: a list of (time, outputs) arrays.
    """
    ys = [np.asarray(y, np.float64) for y in ys]
    if not ys or ys[0].ndim != 2 or ys[0].shape[1] == 0:
        return []
    first = ys[0][0]
    scale = np.maximum(np.abs(first), np.finfo(np.float64).tiny)
    spread = np.max([np.max(np.abs(y - first[None, :]), axis=0, initial=0.0) for y in ys], axis=0)
    bad = [int(j) for j in np.flatnonzero((spread <= 1e-12 * scale) & (first != 0) & np.isfinite(first))]
    if bad:
        warnings.warn(
            f"{what}: output channel{'s' if len(bad) > 1 else ''} {', '.join(map(str, bad))} "
            f"{'are' if len(bad) > 1 else 'is'} constant (value {first[bad[0]]:.4g}); the offset takes a state and "
            "spoils the fit of the other channels: subtract each channel's mean first (y - y.mean(0))",
            UserWarning,
            stacklevel=3,
        )
    return bad
