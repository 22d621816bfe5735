"""Levenberg-Marquardt on an `OutputErrorProblem`, exploiting its structure."""

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import optimistix as optx
from jaxtyping import Array, Float

from ._problem import OutputErrorProblem

_HIGHEST = jax.lax.Precision.HIGHEST


class Solution(eqx.Module):
    """The solver's point, its ``optimistix.RESULTS`` code and ``stats["num_steps"]``
    (the fields of ``optimistix.Solution`` that refine reads)."""

    value: Float[Array, " parameters"]
    result: optx.RESULTS
    stats: dict


def levenberg_marquardt(
    problem: OutputErrorProblem,
    theta0: Float[Array, " parameters"],
    *,
    max_steps: int,
    rtol: float,
    atol: float,
    ftol: float,
) -> Solution:
    r"""Levenberg-Marquardt on the residuals of :func:`refine`, step for step the
    algorithm of ``optimistix.LevenbergMarquardt`` (damped normal equations
    ``(J^T J + \lambda I) p = J^T r`` with ``\lambda = 1 / step_size``, its classical
    trust-region update 0.01 / 0.99 / x3.5 / x0.25 and its Cauchy termination on
    ``rtol``, ``atol`` with the max norm), but with the structure exploited:

    - the sensitivities come from one blocked pass (:mod:`locojax._refine._sensitivity`)
      instead of one forward-mode tangent per parameter through the scan;
    - ``J^T J`` and ``J^T r`` are ``Z^T Z`` of ``Z = [J r]``, formed only at accepted
      points as sums of block kernels, ``J`` itself never formed
      (:func:`locojax._refine._sensitivity.residual_gram`); a rejected step costs one simulation and a
      (parameters x parameters) Cholesky;
    - the contraction map of A enters by the chain rule on the (n^2, n^2) block of
      the normal equations, not on the tall Jacobian;
    - two extra successful stops: MINPACK's ``ftol`` test (an accepted step whose
      actual and predicted relative decreases of the loss are both at most ``ftol``, the
      actual one at most twice the predicted), and a rejected step whose predicted
      decrease is below 10 eps times the loss (no step can lower it measurably).
    """
    residual, normal_equations = problem.residual, problem.normal_equations
    dtype, npar = theta0.dtype, theta0.size
    eye = jnp.eye(npar, dtype=dtype)

    def damped_step(G, g, step_size):
        big = step_size > jnp.finfo(dtype).eps
        lam = jnp.where(big, 1 / jnp.where(big, step_size, 1.0), jnp.finfo(dtype).max)
        factor = jsl.cho_factor(G + lam * eye, lower=True)
        return jsl.cho_solve(factor, g)

    def cond(carry):
        *_, terminate, num_steps = carry
        return jnp.invert(terminate) & (num_steps < max_steps)

    def body(carry):
        y, y_eval, r, G, g, step_size, first, _, num_steps = carry
        r_eval = residual(y_eval)
        d = y_eval - y
        predicted = jnp.dot(d, g, precision=_HIGHEST) + 0.5 * jnp.dot(d, jnp.dot(G, d, precision=_HIGHEST), precision=_HIGHEST)
        f_diff = 0.5 * jnp.sum(r_eval**2) - 0.5 * jnp.sum(r**2)
        accept = (f_diff <= 0.01 * predicted) | first
        good = (f_diff < 0.99 * predicted) & (predicted < 0) & jnp.invert(first)
        mul = jnp.where(accept, jnp.where(good, 3.5, 1.0), 0.25)

        def accepted(_):
            r_new, G_new, g_new = normal_equations(y_eval)
            y_conv = jnp.max(jnp.abs(d) / (atol + rtol * jnp.abs(y_eval))) < 1
            f_conv = jnp.max(jnp.abs(r_new - r) / (atol + rtol * jnp.abs(r_new))) < 1
            # MINPACK (lmder) ftol test, relative to the loss before the step
            f_old = 0.5 * jnp.sum(r**2)
            small = (jnp.abs(f_diff) <= ftol * f_old) & (-predicted <= ftol * f_old) & (-f_diff <= -2.0 * predicted)
            return y_eval, r_new, G_new, g_new, (y_conv & f_conv) | (small & jnp.invert(first))

        def rejected(_):
            return y, r, G, g, jnp.array(False)

        y, r, G, g, terminate = jax.lax.cond(accept, accepted, rejected, None)
        # Stalled: a rejected step whose predicted decrease is within rounding of the
        # loss cannot be resolved by any smaller step either (the gradient is at noise
        # level); without this, the gauge directions of the state basis (zero curvature)
        # keep the y-test of the Cauchy rule failing while the trust region shrinks to 0.
        loss_half = 0.5 * jnp.sum(r**2)
        stalled = jnp.invert(accept) & (-predicted <= 10 * jnp.finfo(dtype).eps * loss_half)
        terminate = terminate | stalled
        step_size = mul * step_size
        y_eval = y - damped_step(G, g, step_size)
        return y, y_eval, r, G, g, step_size, jnp.array(False), terminate, num_steps + 1

    nres = problem.Ys.size + npar
    zeros_r, zeros_G = jnp.zeros(nres, dtype), jnp.zeros((npar, npar), dtype)
    init = (theta0, theta0, zeros_r, zeros_G, jnp.zeros(npar, dtype), jnp.array(1.0, dtype), jnp.array(True), jnp.array(False), jnp.array(0))
    y, *_, terminate, num_steps = jax.lax.while_loop(cond, body, init)
    result = optx.RESULTS.where(terminate, optx.RESULTS.successful, optx.RESULTS.nonlinear_max_steps_reached)
    return Solution(value=y, result=result, stats={"num_steps": num_steps})
