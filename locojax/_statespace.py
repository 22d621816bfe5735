"""Discrete-time linear state-space models and their simulation.

Conventions (used throughout locojax): signals are time-major arrays, ``u`` of
shape ``(time, inputs)`` and ``y`` of shape ``(time, outputs)``. A model with no
inputs (an autonomous oscillator) takes ``u`` of shape ``(time, 0)``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _checks

_HIGHEST = jax.lax.Precision.HIGHEST


class StateSpace(eqx.Module):
    r"""x_{t+1} = A x_t + B u_t,  y_t = C x_t + D u_t  (method.md eq. 5).

    Sizes are derived from the matrix shapes: ``A`` is (n, n), ``B`` (n, m),
    ``C`` (p, n), ``D`` (p, m). Identified models are unique only up to a change
    of state basis, so compare eigenvalues, Markov parameters or simulated
    outputs, never raw entries.
    """

    A: Float[Array, "states states"]
    B: Float[Array, "states inputs"]
    C: Float[Array, "outputs states"]
    D: Float[Array, "outputs inputs"]

    def __init__(self, A, B, C, D=None):
        A, B, C = _array(A), _array(B), _array(C)
        if D is None:
            D = jnp.zeros((C.shape[0] if C.ndim == 2 else 0, B.shape[1] if B.ndim == 2 else 0), A.dtype)
        self.A, self.B, self.C, self.D = A, B, C, _array(D)

    def __check_init__(self):
        for name in ("A", "B", "C", "D"):
            if getattr(self, name).ndim != 2:
                raise ValueError(f"StateSpace: {name} must be a 2-D matrix, got shape {getattr(self, name).shape}")
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"StateSpace: A must be square, got shape {self.A.shape}")
        if self.B.shape[0] != n:
            raise ValueError(f"StateSpace: B must have {n} rows (the order of A), got shape {self.B.shape}")
        if self.C.shape[1] != n:
            raise ValueError(f"StateSpace: C must have {n} columns (the order of A), got shape {self.C.shape}")
        if self.D.shape != (self.C.shape[0], self.B.shape[1]):
            raise ValueError(
                f"StateSpace: D must have shape (outputs, inputs) = {(self.C.shape[0], self.B.shape[1])}, "
                f"got {self.D.shape}"
            )

    @property
    def nstates(self) -> int:
        return self.A.shape[0]

    @property
    def ninputs(self) -> int:
        return self.B.shape[1]

    @property
    def noutputs(self) -> int:
        return self.C.shape[0]

    def spectral_radius(self) -> Float[Array, ""]:
        """Largest eigenvalue modulus of A (< 1 means asymptotically stable)."""
        if self.nstates == 0:
            return jnp.zeros((), self.A.dtype)
        if not isinstance(self.A, jax.core.Tracer):  # concrete: LAPACK on the host, nothing to compile
            return jax.device_put(np.max(np.abs(np.linalg.eigvals(np.asarray(self.A)))).astype(self.A.dtype))
        return jnp.max(jnp.abs(jnp.linalg.eigvals(self.A)))


def _array(x):
    """``jnp.asarray(x)``; a NumPy array is copied to the device by ``device_put`` (a copy,
    so later changes to ``x`` cannot show through; ``jnp.asarray`` compiles a program per
    new shape for it)."""
    return jax.device_put(np.array(x)) if isinstance(x, np.ndarray) else jnp.asarray(x)


def _check_signal(model: StateSpace, u, x0):
    _checks.signal("simulate", "u", u, model.ninputs, hint=" for this model")
    if x0 is not None and x0.shape != (model.nstates,):
        raise ValueError(f"simulate: x0 must have shape ({model.nstates},), got {x0.shape}")


@eqx.filter_jit
def simulate(
    model: StateSpace,
    u: Float[ArrayLike, "time inputs"],
    x0: Float[ArrayLike, " states"] | None = None,
    *,
    block: int = 1,
) -> Float[Array, "time outputs"]:
    """Output of ``model`` driven by ``u`` from initial state ``x0`` (zero by default).

    Runs a ``lax.scan`` over time; jit-compiled, differentiable with respect to
    the model, the input and the initial state, and vmappable over any of them
    (``jax.vmap(simulate, in_axes=(0, None, None))`` for a batch of models).

    ``block`` K > 1 runs the lifted recursion (`_lifted`): K time steps per scan step
    and every output in one matrix product after the scan. The same outputs up to
    rounding, with K times fewer sequential steps: for a batch of small systems on a CPU
    the scan's steps cost more in overhead than in arithmetic (64 paths of the
    pretrained model's 36-state cascade, 1200 frames, float32, one core: 12.9 ms plain,
    6.2 ms at K = 4, 8.5 ms at K = 8; measured). Its extra arithmetic grows as K^2.
    """
    u = jnp.asarray(u)
    _check_signal(model, u, x0)
    if isinstance(block, bool) or not isinstance(block, int) or block < 1:
        raise ValueError(f"simulate: block must be a positive int (time steps per scan step), got {block!r}")
    dtype = jnp.result_type(model.A.dtype, u.dtype)
    x = jnp.zeros(model.nstates, dtype) if x0 is None else jnp.asarray(x0, dtype)
    if block > 1:
        return _lifted(model, u.astype(dtype), x, block)

    def step(x, u_t):
        y_t = jnp.dot(model.C, x, precision=_HIGHEST) + jnp.dot(model.D, u_t, precision=_HIGHEST)
        x_next = jnp.dot(model.A, x, precision=_HIGHEST) + jnp.dot(model.B, u_t, precision=_HIGHEST)
        return x_next, y_t

    _, y = jax.lax.scan(step, x, u.astype(dtype))
    return y


def _lifted(model: StateSpace, u, x, K: int):
    r"""Eq. 5, K steps at a time (`_lifted_states`, `_lifted_maps`): y_b = O x_b + L u_b."""
    xs, ub = _lifted_states(model, u, x, K)
    O, L = _lifted_maps(model, K, x.dtype)
    y = jnp.dot(xs, O.T, precision=_HIGHEST) + jnp.dot(ub, L.T, precision=_HIGHEST)
    return y.reshape(ub.shape[0] * K, model.noutputs)[: u.shape[0]]


def _lifted_states(model: StateSpace, u, x, K: int):
    r"""The states x_b at the starts of K-step blocks and the blocks' stacked inputs u_b
    (u padded with zeros to whole blocks): with A^i the matrix powers,

        x_{b+1} = A^K x_b + [A^{K-1} B, ..., A B, B] u_b.
    """
    T, m = u.shape
    nb = -(-T // K)
    ub = jnp.concatenate([u, jnp.zeros((nb * K - T, m), u.dtype)]).reshape(nb, K * m)
    A, B = model.A.astype(x.dtype), model.B.astype(x.dtype)
    powers = _powers(A, K)
    step_mat = jnp.concatenate(
        [powers[K].T] + [jnp.dot(powers[K - 1 - j], B, precision=_HIGHEST).T for j in range(K)], axis=0
    )

    def step(x, u_b):
        return jnp.dot(jnp.concatenate([x, u_b]), step_mat, precision=_HIGHEST), x

    _, xs = jax.lax.scan(step, x, ub)
    return xs, ub


def _lifted_maps(model: StateSpace, K: int, dtype):
    r"""The block's outputs y_b = O x_b + L u_b (K outputs stacked, as u_b):
    O = [C; C A; ...; C A^{K-1}] and L lower block-triangular Toeplitz, D on its diagonal
    and C A^{i-1-j} B in block (i, j < i)."""
    A, B, C, D = (a.astype(dtype) for a in (model.A, model.B, model.C, model.D))
    powers = _powers(A, K - 1)
    cab = [jnp.dot(C, jnp.dot(P, B, precision=_HIGHEST), precision=_HIGHEST) for P in powers[: K - 1]]
    zero = jnp.zeros_like(D)
    L = jnp.block([[cab[i - 1 - j] if j < i else (D if j == i else zero) for j in range(K)] for i in range(K)])
    O = jnp.concatenate([jnp.dot(C, P, precision=_HIGHEST) for P in powers], axis=0)
    return O, L


def _powers(A, k: int) -> list:
    """[I, A, ..., A^k]."""
    out = [jnp.eye(A.shape[0], dtype=A.dtype)]
    for _ in range(k):
        out.append(jnp.dot(A, out[-1], precision=_HIGHEST))
    return out


def markov_parameters(model: StateSpace, count: int) -> Float[Array, "count outputs inputs"]:
    """Markov parameters D, CB, CAB, ..., C A^{count-2} B (the impulse response)."""

    def step(Ak_B, _):
        return jnp.dot(model.A, Ak_B, precision=_HIGHEST), jnp.dot(model.C, Ak_B, precision=_HIGHEST)

    _, cakb = jax.lax.scan(step, model.B, None, length=max(count - 1, 0))
    return jnp.concatenate([model.D[None], cakb], axis=0)[:count]
