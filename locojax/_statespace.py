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
) -> Float[Array, "time outputs"]:
    """Output of ``model`` driven by ``u`` from initial state ``x0`` (zero by default).

    Runs a ``lax.scan`` over time; jit-compiled, differentiable with respect to
    the model, the input and the initial state, and vmappable over any of them
    (``jax.vmap(simulate, in_axes=(0, None, None))`` for a batch of models).
    """
    u = jnp.asarray(u)
    _check_signal(model, u, x0)
    dtype = jnp.result_type(model.A.dtype, u.dtype)
    x = jnp.zeros(model.nstates, dtype) if x0 is None else jnp.asarray(x0, dtype)

    def step(x, u_t):
        y_t = jnp.dot(model.C, x, precision=_HIGHEST) + jnp.dot(model.D, u_t, precision=_HIGHEST)
        x_next = jnp.dot(model.A, x, precision=_HIGHEST) + jnp.dot(model.B, u_t, precision=_HIGHEST)
        return x_next, y_t

    _, y = jax.lax.scan(step, x, u.astype(dtype))
    return y


def markov_parameters(model: StateSpace, count: int) -> Float[Array, "count outputs inputs"]:
    """Markov parameters D, CB, CAB, ..., C A^{count-2} B (the impulse response)."""

    def step(Ak_B, _):
        return jnp.dot(model.A, Ak_B, precision=_HIGHEST), jnp.dot(model.C, Ak_B, precision=_HIGHEST)

    _, cakb = jax.lax.scan(step, model.B, None, length=max(count - 1, 0))
    return jnp.concatenate([model.D[None], cakb], axis=0)[:count]
