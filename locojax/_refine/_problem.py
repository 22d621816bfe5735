"""The output-error problem of `refine` in the solver's flat parameters (the loss of
the `locojax._refine._refine` module docstring): one definition of the realisation, the
residual, the loss and the normal equations, used by every solver."""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jaxtyping import Array, Float, Int

from ._sensitivity import residual_gram, simulate_blocked

_HIGHEST = jax.lax.Precision.HIGHEST


def contraction(M: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """M -> M chol(I + M^T M)^{-T}: smooth, onto the open unit spectral-norm ball."""
    n = M.shape[0]
    Lm = jnp.linalg.cholesky(jnp.eye(n, dtype=M.dtype) + jnp.dot(M.T, M, precision=_HIGHEST))
    return jsl.solve_triangular(Lm, M.T, lower=True).T


def contraction_inverse(N: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """Inverse of :func:`contraction` for ||N||_2 < 1: M = N L^T with L^T L = (I - N^T N)^{-1}."""
    n = N.shape[0]
    G = jnp.linalg.inv(jnp.eye(n, dtype=N.dtype) - jnp.dot(N.T, N, precision=_HIGHEST))
    G = 0.5 * (G + G.T)
    # L^T is upper triangular: the "reversed" Cholesky factor, via the exchange matrix.
    Jx = jnp.eye(n, dtype=N.dtype)[::-1]
    Lt = Jx @ jnp.linalg.cholesky(Jx @ G @ Jx) @ Jx
    return jnp.dot(N, Lt, precision=_HIGHEST)


class OutputErrorProblem(eqx.Module):
    """Residuals of the simulation error (and the pull toward the start) as functions of
    the flat parameter vector ``theta``.

    ``fixed`` holds A, B, C, D and x0 (experiments, states) in the solver's basis and
    normalised units; the names in ``fit`` are replaced by ``unravel(theta)``, A through
    ``max_radius * contraction(M)`` when ``constrained``. ``phi0`` is the realised start,
    flat in sorted-name order. ``Us``, ``Ys`` are (experiments, time, channels), zero
    padded past each experiment's ``lengths``; ``weight`` is the padding mask (K, T, 1).
    """

    fixed: dict
    phi0: Float[Array, " parameters"]
    Us: Float[Array, "experiments time inputs"]
    Ys: Float[Array, "experiments time outputs"]
    weight: Float[Array, "experiments time 1"]
    lengths: Int[Array, " experiments"]
    nvalid: Float[Array, ""]
    max_radius: Float[Array, ""]
    regularisation: Float[Array, ""]
    unravel: Callable = eqx.field(static=True)
    fit: tuple[str, ...] = eqx.field(static=True)
    constrained: bool = eqx.field(static=True)

    @property
    def keys(self) -> list[str]:
        return sorted(self.fit)  # the order of ravel_pytree over the theta dict

    @property
    def fit_A(self) -> bool:
        return self.constrained and "A" in self.fit

    def realise(self, theta: Float[Array, " parameters"]) -> dict:
        """The matrices (A, B, C, D, x0) at ``theta``."""
        tree = self.unravel(theta)
        mats = dict(self.fixed)
        mats.update(tree)
        if self.fit_A:
            mats["A"] = self.max_radius * contraction(tree["A"])
        return mats

    def flat(self, mats: dict) -> Float[Array, " parameters"]:
        return jnp.concatenate([mats[k].reshape(-1) for k in self.keys])

    def data_residual(self, mats: dict) -> Float[Array, "experiments time outputs"]:
        """(simulated - measured) outputs, masked and divided by sqrt(valid samples)."""
        sim = lambda u, x: simulate_blocked(mats["A"], mats["B"], mats["C"], mats["D"], x, u)
        Yhat = jax.vmap(sim)(self.Us, mats["x0"])
        return (Yhat - self.Ys) * self.weight / jnp.sqrt(self.nvalid)

    def regularisation_residual(self, mats: dict) -> Float[Array, " parameters"]:
        return jnp.sqrt(self.regularisation) * (self.flat(mats) - self.phi0)

    def residual(self, theta: Float[Array, " parameters"]) -> Float[Array, " residuals"]:
        """All residuals: data first, then the pull toward the start."""
        mats = self.realise(theta)
        return jnp.concatenate([self.data_residual(mats).reshape(-1), self.regularisation_residual(mats)])

    def loss(self, theta: Float[Array, " parameters"]) -> Float[Array, ""]:
        """The training loss reported to the user: the data term alone."""
        return jnp.sum(self.data_residual(self.realise(theta)) ** 2)

    def normal_equations(self, theta: Float[Array, " parameters"]):
        """``(r, J^T J, J^T r)`` at ``theta``, with J the Jacobian of :meth:`residual`,
        from one blocked sensitivity pass per experiment (J itself is never formed)."""
        tree = self.unravel(theta)
        mats = self.realise(theta)
        n, m = self.fixed["B"].shape
        p = self.fixed["C"].shape[0]
        K = self.Us.shape[0]
        # Static map from theta (ravel order: sorted keys, each row-major) to the columns
        # of the assembled normal equations, laid out [M = [A B] (a, c) | C | D | x0 (k, a)]
        # as residual_gram lays them out (M row-major over n + m columns).
        nm, ns = n * (n + m), n * (n + m) + p * n + p * m
        grid = np.arange(nm).reshape(n, n + m)
        where = {
            "A": grid[:, :n].reshape(-1),
            "B": grid[:, n:].reshape(-1),
            "C": nm + np.arange(p * n),
            "D": nm + p * n + np.arange(p * m),
            "x0": ns + np.arange(K * n),
        }
        perm = np.concatenate([where[k] for k in self.keys])
        sens = lambda x, u, y, length: residual_gram(mats["A"], mats["B"], mats["C"], mats["D"], x, u, y, length)
        Gk, rd = jax.vmap(sens)(mats["x0"], self.Us, self.Ys, self.lengths)  # Z^T Z per experiment, Z = [J r]
        Gk = Gk / self.nvalid
        rd = rd / jnp.sqrt(self.nvalid)
        # Assemble [shared | x0_1 .. x0_K]: experiments share A, B, C, D; each x0 acts on
        # its own experiment's rows only.
        s_idx = np.concatenate([np.arange(nm), nm + n + np.arange(p * n + p * m)])
        x_idx = nm + np.arange(n)
        G_ss = jnp.sum(Gk[:, s_idx][:, :, s_idx], axis=0)
        G_sx = jnp.concatenate(list(Gk[:, s_idx][:, :, x_idx]), axis=1)
        G_xx = jsl.block_diag(*Gk[:, x_idx][:, :, x_idx])
        G_nat = jnp.concatenate([jnp.concatenate([G_ss, G_sx], axis=1), jnp.concatenate([G_sx.T, G_xx], axis=1)], axis=0)
        g_nat = jnp.concatenate([jnp.sum(Gk[:, s_idx, -1], axis=0), Gk[:, x_idx, -1].reshape(-1)])
        G, g = G_nat[perm][:, perm], g_nat[perm]
        rr = self.regularisation_residual(mats)
        eye = jnp.eye(theta.size, dtype=theta.dtype)
        sreg = jnp.sqrt(self.regularisation)
        if self.fit_A:
            # Chain rule through A = r contraction(M) on the A block (first in ravel order).
            a = n * n
            DA = jax.jacfwd(lambda M: self.max_radius * contraction(M))(tree["A"]).reshape(a, a)
            Dm = eye.at[:a, :a].set(DA)
            G = G.at[:a, :].set(jnp.dot(DA.T, G[:a, :], precision=_HIGHEST))
            G = G.at[:, :a].set(jnp.dot(G[:, :a], DA, precision=_HIGHEST))
            g = g.at[:a].set(jnp.dot(DA.T, g[:a], precision=_HIGHEST))
            G = G + self.regularisation * jnp.dot(Dm.T, Dm, precision=_HIGHEST)
            g = g + sreg * jnp.dot(Dm.T, rr, precision=_HIGHEST)
        else:
            G = G + self.regularisation * eye
            g = g + sreg * rr
        return jnp.concatenate([rd.reshape(-1), rr]), 0.5 * (G + G.T), g
