"""Checks of identification data that warn rather than refuse."""

import warnings

import numpy as np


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
