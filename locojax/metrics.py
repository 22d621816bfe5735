r"""Fit metrics for simulated or predicted outputs (time-major ``(time, channels)`` arrays).

For one channel with measured y, model output yhat, error e = y - yhat and mean ybar:

* VAF (variance accounted for), in %:   100 * (1 - var(e) / var(y))
* NRMSE (RMS error over the RMS deviation of y from its mean, a fraction):
  ||e||_2 / ||y - ybar||_2
* fit (the MATLAB ``compare`` figure), in %:   100 * (1 - NRMSE)

var() is the population variance (mean removed); so VAF ignores a constant offset in the
error, while NRMSE and fit do not. A perfect model gives VAF = fit = 100 and NRMSE = 0.
A channel of constant y has zero variance: its metrics are NaN.

Every function takes ``y`` and ``yhat`` of the same shape, (time,) or (time, channels),
and ``aggregate``:

* ``"mean"`` (default): the mean over channels of the per-channel figures;
* ``"none"``: one figure per channel, shape (channels,);
* ``"pooled"``: one figure from all channels together (total error energy over total
  signal energy), which weights channels by their variance.
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

_AGGREGATES = ("mean", "none", "pooled")


def _prepare(y, yhat, aggregate: str, name: str):
    y = jnp.asarray(y)
    yhat = jnp.asarray(yhat)
    if aggregate not in _AGGREGATES:
        raise ValueError(f"{name}: aggregate must be one of {_AGGREGATES}, got {aggregate!r}")
    if y.shape != yhat.shape:
        raise ValueError(f"{name}: yhat must have the shape of y {y.shape}, got {yhat.shape}")
    if y.ndim not in (1, 2):
        raise ValueError(f"{name}: y must be (time,) or (time, channels), got shape {y.shape}")
    if y.shape[0] < 2:
        raise ValueError(f"{name}: y needs at least 2 samples, got {y.shape[0]}")
    # float64 if either is float64, else float32 (explicit: strict dtype promotion).
    dtype = jnp.float64 if jnp.float64 in (y.dtype, yhat.dtype) else jnp.float32
    y = y.astype(dtype)
    yhat = yhat.astype(dtype)
    if y.ndim == 1:
        y, yhat = y[:, None], yhat[:, None]
    return y, yhat


def _ratio(num, den, aggregate):
    if aggregate == "pooled":
        return jnp.sum(num) / jnp.sum(den)
    return num / den


def _finish(values, aggregate, squeeze):
    if aggregate == "mean":
        return jnp.mean(values)
    if aggregate == "none" and squeeze:
        return values[0]
    return values


def vaf(
    y: Float[ArrayLike, "time *channels"], yhat: Float[ArrayLike, "time *channels"], aggregate: str = "mean"
) -> Float[Array, "..."]:
    """Variance accounted for, in %: 100 * (1 - var(y - yhat) / var(y)) (module docstring)."""
    squeeze = jnp.ndim(y) == 1
    y, yhat = _prepare(y, yhat, aggregate, "vaf")
    e = y - yhat
    num = jnp.var(e, axis=0)
    den = jnp.var(y, axis=0)
    return _finish(100.0 * (1.0 - _ratio(num, den, aggregate)), aggregate, squeeze)


def nrmse(
    y: Float[ArrayLike, "time *channels"], yhat: Float[ArrayLike, "time *channels"], aggregate: str = "mean"
) -> Float[Array, "..."]:
    """Normalised RMS error, a fraction: ||y - yhat|| / ||y - mean(y)|| (module docstring)."""
    squeeze = jnp.ndim(y) == 1
    y, yhat = _prepare(y, yhat, aggregate, "nrmse")
    num = jnp.sum((y - yhat) ** 2, axis=0)
    den = jnp.sum((y - jnp.mean(y, axis=0, keepdims=True)) ** 2, axis=0)
    return _finish(jnp.sqrt(_ratio(num, den, aggregate)), aggregate, squeeze)


def fit(
    y: Float[ArrayLike, "time *channels"], yhat: Float[ArrayLike, "time *channels"], aggregate: str = "mean"
) -> Float[Array, "..."]:
    """Fit in %: 100 * (1 - NRMSE), the MATLAB ``compare`` figure (module docstring).

    Affine in NRMSE, so every ``aggregate`` (mean, none, pooled) carries over as is."""
    return 100.0 * (1.0 - nrmse(y, yhat, aggregate))
