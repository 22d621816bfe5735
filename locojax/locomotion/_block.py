"""One identified linear block of the locomotion model, with its normalisation."""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._ident import estimate_x0, po_moesp
from .._ident._x0 import x0_host
from .._xp import namespace as _xp
from .._statespace import StateSpace, simulate


class Block(eqx.Module):
    """One identified linear block with its normalisation and default initial state.

    The block maps physical signals: ``y = y_mean + model((u - u_mean) / u_scale)``.
    """

    model: StateSpace
    u_mean: Float[Array, " inputs"]
    u_scale: Float[Array, " inputs"]
    y_mean: Float[Array, " outputs"]
    x0: Float[Array, " states"]

    def normalise(self, u):
        return (u - self.u_mean[None, :]) / self.u_scale[None, :]

    def run(self, u: Float[ArrayLike, "time inputs"], x0=None) -> Float[Array, "time outputs"] | Float[np.ndarray, "time outputs"]:
        x0 = self.x0 if x0 is None else x0
        if not _traced(self, u, x0):
            return _run_host(self, u, x0)
        return self.y_mean[None, :] + simulate(self.model, self.normalise(u), x0)

    def initial_state(self, u, y) -> Float[Array, " states"] | Float[np.ndarray, " states"]:
        """x0 fitted to recorded ``u``, ``y`` (eq. 16); in numpy for concrete arrays."""
        if not _traced(self, u, y):
            u = (np.asarray(u, np.float64) - np.asarray(self.u_mean)[None, :]) / np.asarray(self.u_scale)[None, :]
            y = np.asarray(y, np.float64) - np.asarray(self.y_mean)[None, :]
            return x0_host(*_matrices(self.model), [u], [y])[0]
        return estimate_x0(self.model, self.normalise(u), y - self.y_mean[None, :])


def _traced(*trees) -> bool:
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(trees))


def _matrices(model: StateSpace):
    return tuple(np.asarray(M, np.float64) for M in (model.A, model.B, model.C, model.D))


def simulate_host(model: StateSpace, u, x0) -> np.ndarray:
    """``simulate(model, u, x0)`` for concrete arrays, in numpy (float64): one-off runs on
    records of any length, which a compiled ``simulate`` would compile per length."""
    A, B, C, D = _matrices(model)
    u = np.asarray(u, np.float64)
    BU, DU = u @ B.T, u @ D.T
    X = np.empty((u.shape[0], A.shape[0]))
    x, At = np.asarray(x0, np.float64), A.T
    for t in range(u.shape[0]):  # x_{t+1} = A x_t + B u_t (eq. 5)
        X[t] = x
        x = x @ At + BU[t]
    return X @ C.T + DU


def _run_host(block: Block, u, x0) -> np.ndarray:
    """:meth:`Block.run` for concrete arrays, in numpy: identification runs every block on
    every trial once, and a compiled ``simulate`` per trial length costs more than this."""
    u = (np.asarray(u, np.float64) - np.asarray(block.u_mean)[None, :]) / np.asarray(block.u_scale)[None, :]
    return np.asarray(block.y_mean)[None, :] + simulate_host(block.model, u, x0)


def _fits(lengths, s, q) -> bool:
    # PO-MOESP's data needs at horizon s (block rows): every experiment has 2 s samples and
    # the stacked Hankel matrix has at least as many columns, sum(T_k - 2 s + 1), as rows 2 s q
    return all(T >= 2 * s for T in lengths) and sum(T - 2 * s + 1 for T in lengths) >= 2 * s * q


def block_horizon(lengths, order, horizon, q, name="block") -> int:
    """The horizon to identify with: ``horizon``, lowered (not below ``order + 1``) until
    the trials give enough Hankel columns. Few or short trials then still identify the
    preset's orders; each block row less costs a little noise rejection. Raises
    ``ValueError`` naming the block, the frames it has and those it needs when even
    ``order + 1`` rows do not fit."""
    s = horizon
    while s > order + 1 and not _fits(lengths, s, q):
        s -= 1
    if _fits(lengths, s, q):
        if s < horizon:
            warnings.warn(
                f"{name}: {sum(lengths)} frames in {len(lengths)} trial{'s' if len(lengths) != 1 else ''} are too few for horizon {horizon} "
                f"at {q} channels; identified with horizon {s} (more or longer trials keep {horizon})",
                UserWarning,
                stacklevel=3,
            )
        return s
    K, s = len(lengths), order + 1
    need = 2 * s * q + K * (2 * s - 1)
    best = next((n for n in range(order - 1, 0, -1) if _fits(lengths, n + 1, q)), None)
    hint = f"lower the orders to {best} (command line: --max-order {best})" if best else "give longer trials"
    raise ValueError(
        f"{name} (order {order}, {q} input and output channels) needs at least {need} frames over "
        f"{K} trial{'s' if K != 1 else ''} (horizon {s}), but they have {sum(lengths)}; "
        f"give more or longer trials, or {hint}"
    )


def fit_block(us, ys, order, horizon, *, stable, max_radius, name="block") -> tuple[Block, list]:
    """Multi-experiment PO-MOESP on normalised data; returns the block and per-trial x0.

    ``horizon`` is lowered where the trials are too few for it (`block_horizon`); ``name``
    (PS, S1..S5) labels its messages."""
    horizon = block_horizon([len(y) for y in ys], order, horizon, us[0].shape[1] + ys[0].shape[1], name)
    cat_u = np.concatenate(us)
    u_mean = cat_u.mean(0) if cat_u.shape[1] else np.zeros(0)
    u_scale = np.maximum(cat_u.std(0), 1e-8) if cat_u.shape[1] else np.ones(0)
    y_mean = np.concatenate(ys).mean(0)
    res = po_moesp(
        [(u - u_mean) / u_scale for u in us],
        [y - y_mean for y in ys],
        order=order,
        horizon=horizon,
        stable=stable,
        max_radius=max_radius,
        x0_samples=None,
    )
    x0s = np.asarray(res.x0)
    # device_put, not jnp.asarray, and NumPy indexing: neither compiles a program per shape
    block = Block(res.model, *(jax.device_put(np.asarray(a, np.float64)) for a in (u_mean, u_scale, y_mean, x0s[0])))
    return block, list(x0s)


def zero_block(n, m, p) -> Block:
    z = jnp.zeros
    return Block(StateSpace(z((n, n)), z((n, m)), z((p, n)), z((p, m))), z(m), z(m), z(p), z(n))


def affine(block: Block):
    """B, D of ``block`` acting on physical input w = [u; 1] (normalisation folded in)."""
    xp = _xp(block.model.B, block.u_scale)
    inv = 1.0 / block.u_scale[None, :]
    B = block.model.B * inv
    D = block.model.D * inv
    return (
        xp.concatenate([B, -(B @ block.u_mean)[:, None]], axis=1),
        xp.concatenate([D, (block.y_mean - D @ block.u_mean)[:, None]], axis=1),
    )
