r"""Output-error refinement of a state-space model through the differentiable simulator.

A subspace estimate (PO-MOESP) minimises no loss a user cares about; this module
minimises the simulation error (the output-error / prediction-error method with
a deterministic predictor, method.md section 7):

.. math::

    L(\theta) = \frac{1}{N} \sum_{k=1}^{K} \sum_{t<T_k} \sum_{i=1}^{p}
        \Big(\frac{\hat y^{(k)}_{t,i}(\theta) - y^{(k)}_{t,i}}{s_i}\Big)^2
        + \lambda \lVert \phi(\theta) - \phi(\theta_0) \rVert^2,

where :math:`\hat y^{(k)}` is ``simulate(model(theta), u_k, x0_k)``, ``N`` the
number of valid samples over all ``K`` experiments, ``s_i`` the standard
deviation of output channel ``i`` over the training data (``normalise=True``,
else 1), and :math:`\phi(\theta)` the realised matrices (A, B, C, D, x0) in the
solver's normalised, certified basis (see below). ``lambda`` is
``regularisation``. Signals are time-major, ``(time, channels)``.

Stability mechanism: a stable parametrisation in a Lyapunov-certified basis.
Let ``r = max_radius`` and ``A0`` the start with ``rho(A0) < r``. Solve
``(A0/r) P (A0/r)^T - P = -I`` (P > 0), take ``P = L L^T`` and change the state
basis to ``x = L x'``. In that basis ``N0 = L^{-1} A0 L / r`` has spectral
norm < 1 (since ``N0 N0^T = I - (L^T L)^{-1}``). A is then parametrised by an
unconstrained ``M`` through the smooth contraction map

.. math::

    A' = r\, M\, \mathrm{chol}(I + M^T M)^{-T}, \qquad
    \lVert A' \rVert_2 < r \;\Rightarrow\; \rho(A) = \rho(A') < r ,

(the Gram matrix of ``M chol(I+M^T M)^{-T}`` is ``I - (L_M^T L_M)^{-1} < I``),
which has an explicit inverse, so the start is represented exactly.
Why this and not a projection or a barrier: optimistix solvers have no
projection hook, a barrier on ``rho`` is non-smooth (eigenvalue derivatives
blow up at repeated eigenvalues), whereas this map is smooth (Cholesky only),
keeps *every* iterate stable, and loses no generality: B and C are fitted in
the same basis, and any model with ``rho(A) < r`` has a realisation whose A is
a contraction in *some* basis ``L`` (the Lyapunov argument above), so the
reachable input-output behaviours are exactly the ``rho < r`` ones. With A
fixed, or ``max_radius=None``, A is not constrained.

Safeguards after the solve (all inside ``jit``): candidates
``theta0 + alpha (theta* - theta0)`` for ``alpha = 1, 1/2, ..., 1/64, 0`` are
evaluated and the largest ``alpha`` whose model has ``rho(A) <= max_radius``
(checked by eigenvalues on the returned A) and whose data loss does not exceed
the start's is returned; ``alpha = 0`` is the start itself, so the training
loss never increases and the model is never less stable than the bound the
start satisfied.
"""

from collections.abc import Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from .. import _checks
from .._ident._x0 import x0_masked
from .._lyapunov import stein
from .._sequential import lapack_map
from .._statespace import StateSpace
from ._lm import levenberg_marquardt
from ._problem import OutputErrorProblem, contraction_inverse

_HIGHEST = jax.lax.Precision.HIGHEST
_FITTABLE = ("A", "B", "C", "D", "x0")
_SOLVERS = ("levenberg_marquardt", "gauss_newton", "bfgs")
_ALPHAS = (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0)


class RefineResult(eqx.Module):
    """Outcome of :func:`refine`.

    - ``model``: the refined :class:`StateSpace`, in the start model's state basis and units.
    - ``x0``: (experiments, states) initial states of the refined model.
    - ``loss``: final training loss (normalised mean squared simulation error, no
      regularisation term); never above ``initial_loss``.
    - ``initial_loss``: the same loss at the start model (with its estimated x0).
    - ``status``: ``optimistix.RESULTS`` code of the solve (``RESULTS.successful`` = 0).
    - ``stats``: ``{"num_steps": solver steps taken}`` (optimistix's name).
    - ``blend``: fraction of the solver's step kept by the safeguard (1: the solver's
      final point, 0: the start was returned).
    """

    model: StateSpace
    x0: Float[Array, "experiments states"]
    loss: Float[Array, ""]
    initial_loss: Float[Array, ""]
    status: optx.RESULTS
    blend: Float[Array, ""]
    stats: dict


# ---------------------------------------------------------------- input handling


def _prepare(model, u, y, x0):
    if not isinstance(model, StateSpace):
        raise ValueError(f"refine: model must be a locojax.StateSpace, got {type(model).__name__}")
    us, ys, multi = _checks.experiment_lists("refine", u, y)
    us, ys = [jnp.asarray(a) for a in us], [jnp.asarray(a) for a in ys]
    n, m, p = model.nstates, model.ninputs, model.noutputs
    for k, (uk, yk) in enumerate(zip(us, ys)):
        tag = f"[{k}]" if multi else ""
        _checks.signal("refine", f"u{tag}", uk, m, hint=" for this model")
        _checks.signal("refine", f"y{tag}", yk, p, hint=" for this model")
        _checks.same_length("refine", f"u{tag}", uk, f"y{tag}", yk)
        if uk.shape[0] < 1:
            raise ValueError(f"refine: u{tag} and y{tag} are empty")
        _checks.finite("refine", f"u{tag}", uk)
        _checks.finite("refine", f"y{tag}", yk)
    for name in ("A", "B", "C", "D"):
        _checks.finite("refine", f"model.{name}", getattr(model, name))
    K, T = len(us), max(uk.shape[0] for uk in us)
    # Pad to a common length and mask: the simulation is causal, so samples past
    # an experiment's end never influence its earlier residuals.
    U = jnp.stack([jnp.pad(uk.astype(jnp.float64), ((0, T - uk.shape[0]), (0, 0))) for uk in us])
    Y = jnp.stack([jnp.pad(yk.astype(jnp.float64), ((0, T - yk.shape[0]), (0, 0))) for yk in ys])
    mask = jnp.stack([(jnp.arange(T) < uk.shape[0]).astype(jnp.float64) for uk in us])
    if x0 is not None:
        x0 = jnp.asarray(x0, jnp.float64)
        if x0.shape == (n,):
            x0 = jnp.broadcast_to(x0, (K, n))
        if x0.shape != (K, n):
            raise ValueError(f"refine: x0 must be None, shape ({n},) or ({K}, {n}) (experiments, states), got {x0.shape}")
        _checks.finite("refine", "x0", x0)
    return U, Y, mask, x0


# ---------------------------------------------------------------- the jitted core


@eqx.filter_jit
def _refine_jit(model, U, Y, mask, x0, *, max_radius, regularisation, fit, constrained, normalise, solver, max_steps, rtol, atol, ftol, throw):
    dtype = jnp.float64
    A0, B0, C0, D0 = (jnp.asarray(getattr(model, k), dtype) for k in ("A", "B", "C", "D"))
    n = A0.shape[0]
    nvalid = jnp.sum(mask)
    w = mask[..., None]

    # Normalised units: u_s = u / su, y_s = y / sy (conditioning; and with
    # normalise=True the loss weights each output channel by 1 / sy^2).
    def _std(X):
        mean = jnp.sum(X * w, axis=(0, 1)) / nvalid
        var = jnp.sum(((X - mean[None, None, :]) * w) ** 2, axis=(0, 1)) / nvalid
        s = jnp.sqrt(var)
        return jnp.where(s > 0, s, jnp.ones_like(s))

    if normalise:
        su, sy = _std(U), _std(Y)
    else:
        su, sy = jnp.ones(U.shape[-1], dtype), jnp.ones(Y.shape[-1], dtype)
    Us, Ys = U / su[None, None, :], Y / sy[None, None, :]
    Bs, Cs, Ds = B0 * su[None, :], C0 / sy[:, None], D0 * su[None, :] / sy[:, None]
    start_s = StateSpace(A0, Bs, Cs, Ds)
    lengths = jnp.sum(mask, axis=1).astype(jnp.int32)  # the mask is a prefix per experiment
    # eq. 16 per experiment; lapack_map: a batched lstsq can deadlock XLA's CPU pool
    X0 = lapack_map(lambda u, y, length: x0_masked(start_s, u, y, length), Us, Ys, lengths) if x0 is None else x0

    rho0 = start_s.spectral_radius()
    if constrained:
        # Lyapunov-certified basis x = L x' (module docstring).
        r = max_radius
        safe_A0 = jnp.where(rho0 < r, A0, A0 * (0.5 * r / jnp.maximum(rho0, 1e-300)))
        L = jnp.linalg.cholesky(stein(safe_A0 / r))
    else:
        L = jnp.eye(n, dtype=dtype)
    Linv = jsl.solve_triangular(L, jnp.eye(n, dtype=dtype), lower=True)
    At = jnp.dot(Linv, jnp.dot(A0, L, precision=_HIGHEST), precision=_HIGHEST)
    fixed = dict(
        A=At,
        B=jnp.dot(Linv, Bs, precision=_HIGHEST),
        C=jnp.dot(Cs, L, precision=_HIGHEST),
        D=Ds,
        x0=jnp.dot(X0, Linv.T, precision=_HIGHEST),
    )
    theta0 = {k: fixed[k] for k in fit}
    if constrained and "A" in fit:
        theta0["A"] = contraction_inverse(At / max_radius)
    # One flat parameter vector and one flat residual vector: lineax then works on a
    # single dense block instead of a pytree of blocks (much faster to compile).
    theta0, unravel = jax.flatten_util.ravel_pytree(theta0)
    problem = OutputErrorProblem(
        fixed=fixed,
        phi0=jnp.zeros(theta0.size, dtype),
        Us=Us,
        Ys=Ys,
        weight=w,
        lengths=lengths,
        nvalid=nvalid,
        max_radius=jnp.asarray(max_radius, dtype),
        regularisation=jnp.asarray(regularisation, dtype),
        unravel=unravel,
        fit=fit,
        constrained=constrained,
    )
    problem = eqx.tree_at(lambda pr: pr.phi0, problem, problem.flat(problem.realise(theta0)))

    if solver == "levenberg_marquardt":
        sol = levenberg_marquardt(problem, theta0, max_steps=max_steps, rtol=rtol, atol=atol, ftol=ftol)
    elif solver == "gauss_newton":
        # The state-basis gauge makes the Jacobian rank deficient: SVD gives the minimum-norm step.
        gn = optx.GaussNewton(rtol, atol, linear_solver=lx.SVD())
        sol = optx.least_squares(lambda theta, _: problem.residual(theta), gn, theta0, max_steps=max_steps, throw=False)
    else:
        objective = lambda theta, _: jnp.sum(problem.residual(theta) ** 2)
        sol = optx.minimise(objective, optx.BFGS(rtol, atol), theta0, max_steps=max_steps, throw=False)

    # Back to the start's basis and units: x = L x', B = L B'/su, C = sy C' L^{-1}, D = sy D' / su.
    def to_original(mats):
        A = jnp.dot(L, jnp.dot(mats["A"], Linv, precision=_HIGHEST), precision=_HIGHEST) if "A" in fit else A0
        B = jnp.dot(L, mats["B"], precision=_HIGHEST) / su[None, :] if "B" in fit else B0
        C = jnp.dot(mats["C"], Linv, precision=_HIGHEST) * sy[:, None] if "C" in fit else C0
        D = mats["D"] * sy[:, None] / su[None, :] if "D" in fit else D0
        x = jnp.dot(mats["x0"], L.T, precision=_HIGHEST) if "x0" in fit else X0
        return StateSpace(A, B, C, D), x

    loss0 = problem.loss(theta0)
    bound = max_radius if constrained else jnp.inf

    def candidate(alpha):
        theta = theta0 + alpha * (sol.value - theta0)
        ss, x = to_original(problem.realise(theta))
        loss = problem.loss(theta)
        ok = jnp.isfinite(loss) & (loss <= loss0) & jnp.all(jnp.isfinite(ss.A))
        if constrained and "A" in fit:
            ok = ok & (StateSpace(jnp.where(jnp.isfinite(ss.A), ss.A, 0.0), ss.B, ss.C, ss.D).spectral_radius() <= bound)
        return ss, x, loss, ok

    # The largest alpha whose candidate is feasible, tried in turn (usually the first);
    # alpha = 0 is the start itself, always feasible.
    alphas = jnp.asarray(_ALPHAS, dtype)
    model0, x_start = to_original(problem.realise(theta0))

    def try_next(carry):
        i, _, best = carry
        ss, x, loss, ok = candidate(alphas[i])
        best = jax.tree_util.tree_map(lambda new, old: jnp.where(ok, new, old), (ss, x, loss, i), best)
        return i + 1, ok, best

    last = len(_ALPHAS) - 1
    start = (model0, x_start, loss0, jnp.asarray(last))
    *_, (model_out, x_out, loss_out, pick) = jax.lax.while_loop(
        lambda c: (c[0] < last) & jnp.invert(c[1]), try_next, (jnp.asarray(0), jnp.asarray(False), start)
    )
    # Fixed parts are returned bit-for-bit (no basis round trip).
    model_out = StateSpace(
        *(model_out_k if k in fit else getattr(model, k) for k, model_out_k in zip("ABCD", (model_out.A, model_out.B, model_out.C, model_out.D)))
    )

    result = sol.result
    start_ok = (rho0 <= bound) | jnp.asarray("A" not in fit)
    result = optx.RESULTS.where(start_ok, result, optx.RESULTS.nonlinear_divergence)
    if throw:
        model_out = eqx.error_if(
            model_out,
            ~start_ok,
            "refine: the start model has spectral radius above max_radius; pass a stable start "
            "(po_moesp(..., stable=True)) or max_radius=None",
        )
        model_out = eqx.error_if(
            model_out,
            result != optx.RESULTS.successful,
            "refine: the solver did not converge (max_steps reached or non-finite values); "
            "raise max_steps, loosen rtol/atol, or pass throw=False to accept the best safe iterate",
        )
    return RefineResult(
        model=model_out,
        x0=x_out,
        loss=loss_out,
        initial_loss=loss0,
        status=result,
        blend=alphas[pick],
        stats={"num_steps": jnp.asarray(sol.stats["num_steps"])},
    )


def refine(
    model: StateSpace,
    u: Float[ArrayLike, "time inputs"] | Sequence[Float[ArrayLike, "_ inputs"]],
    y: Float[ArrayLike, "time outputs"] | Sequence[Float[ArrayLike, "_ outputs"]],
    x0: Float[ArrayLike, " states"] | Float[ArrayLike, "experiments states"] | None = None,
    *,
    fit: Sequence[str] = ("A", "B", "C", "D", "x0"),
    max_radius: float | None = 0.999,
    regularisation: float = 0.0,
    normalise: bool = True,
    solver: Literal["levenberg_marquardt", "gauss_newton", "bfgs"] = "levenberg_marquardt",
    max_steps: int = 200,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    ftol: float = 1e-8,
    throw: bool = True,
) -> RefineResult:
    r"""Refine ``model`` by minimising its simulation (output) error on ``(u, y)``.

    Minimises the loss in the module docstring, the mean over valid samples of the
    squared simulation error of ``locojax.simulate`` (per output channel divided by
    that channel's standard deviation when ``normalise=True``), plus
    ``regularisation * ||phi - phi0||^2`` toward the start, by Levenberg-Marquardt on
    exact sensitivities (default) or optimistix's Gauss-Newton / BFGS, jit-compiled end
    to end (one compilation per shape and option set).

    Arguments:
        model: start model, e.g. ``po_moesp(u, y, n, s, stable=True).model``; its
          ``rho(A)`` must not exceed ``max_radius``.
        u, y: one experiment as ``(time, inputs)`` / ``(time, outputs)`` arrays, or
          two equal-length sequences of them (one per experiment; lengths may differ).
        x0: initial states; ``None`` estimates them by least squares given the start
          model (method.md eq. 16), ``(states,)`` is used for every experiment, or
          ``(experiments, states)``.
        fit: which of ``"A", "B", "C", "D", "x0"`` to optimise; the others are kept
          bit-for-bit (e.g. drop ``"D"`` to keep ``D = 0``, drop ``"C"`` to fix C).
        max_radius: spectral-radius bound kept by every iterate (stable
          parametrisation, see the module docstring); ``None`` leaves A unconstrained.
        regularisation: weight of the squared distance to the start (in normalised
          units and the solver's state basis).
        normalise: scale signals per channel by their standard deviation (also weights
          the loss per output channel, so it reads like summed ``1 - VAF``).
        solver: ``"levenberg_marquardt"`` (default), ``"gauss_newton"`` or ``"bfgs"``.
        max_steps, rtol, atol: solver limits and tolerances (optimistix's
          Cauchy termination: every parameter and residual changes by less than
          ``atol + rtol |value|``).
        ftol: Levenberg-Marquardt also stops when an accepted step lowers the loss by at
          most ``ftol`` relative and predicted no more (MINPACK's test); 0 disables it.
        throw: raise if the solve fails (e.g. ``max_steps`` reached); with ``False``
          the best safe iterate is returned and ``status`` says what happened.
          When the unconstrained optimum lies outside ``max_radius`` the parametrisation
          only approaches the bound asymptotically, so expect ``max_steps`` to be reached
          there: use ``throw=False`` (the returned iterate is still stable and no worse).

    Cost: ``solver="levenberg_marquardt"`` runs the algorithm of
    ``optimistix.LevenbergMarquardt`` (same damping, trust-region update and Cauchy
    termination) with the structure exploited: at each accepted point one blocked
    sensitivity pass (:mod:`locojax._refine._sensitivity`, ``T / 16`` sequential steps instead of
    ``T``) gives ``J^T J`` and ``J^T r`` as sums of block kernels, without forming the
    ``(T p, P)`` Jacobian (:func:`locojax._refine._sensitivity.residual_gram`); a rejected step
    costs one simulation and a ``P x P`` Cholesky (``P = n^2 + nm + pn + pm + Kn``
    parameters). It also stops (successfully) when a rejected step's predicted decrease
    is below rounding of the loss. Measured (2-core CPU, ``T = 2000``): 1-2 ms per step
    for n = 4, p = 2 and 4-6 ms for n = 8, p = 3.
    ``"gauss_newton"`` and ``"bfgs"`` use optimistix on the same residuals
    (forward/reverse-mode derivatives through the blocked simulation, slower). The solve is a
    ``lax.while_loop``: not reverse-mode differentiable.

    Returns:
        a :class:`RefineResult`. ``loss <= initial_loss`` always; if the solver's point
        would raise the loss or break the bound, a blend toward the start (possibly the
        start itself) is returned.

    Many models at once (same shapes, same data)::

        batch = jax.vmap(lambda m: locojax.refine(m, u, y, throw=False))(models)

    where ``models`` is a ``StateSpace`` whose arrays carry a leading batch axis.
    """
    fit = tuple(fit)
    bad = [k for k in fit if k not in _FITTABLE]
    if bad or len(set(fit)) != len(fit):
        raise ValueError(f"refine: fit must be distinct names among {_FITTABLE}, got {fit}")
    if not fit:
        raise ValueError("refine: fit is empty; name at least one of 'A', 'B', 'C', 'D', 'x0'")
    if solver not in _SOLVERS:
        raise ValueError(f"refine: solver must be one of {_SOLVERS}, got {solver!r}")
    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise ValueError(f"refine: max_steps must be a positive int, got {max_steps!r}")
    if max_radius is not None and not (0.0 < float(max_radius)):
        raise ValueError(f"refine: max_radius must be positive or None, got {max_radius!r}")
    if not (float(ftol) >= 0.0 and np.isfinite(float(ftol))):
        raise ValueError(f"refine: ftol must be a finite number >= 0, got {ftol!r}")
    if float(regularisation) < 0.0 or not np.isfinite(float(regularisation)):
        raise ValueError(f"refine: regularisation must be a finite number >= 0, got {regularisation!r}")
    U, Y, mask, x0 = _prepare(model, u, y, x0)
    constrained = max_radius is not None and "A" in fit
    if constrained and not _checks.is_traced(model.A):
        rho0 = float(np.max(np.abs(np.linalg.eigvals(np.asarray(model.A))), initial=0.0))
        if rho0 > float(max_radius):
            raise ValueError(
                f"refine: model has spectral radius {rho0:.6g} > max_radius={max_radius}; pass a stable "
                "start (e.g. po_moesp(..., stable=True)), raise max_radius, or max_radius=None"
            )
    radius = jnp.asarray(1.0 if max_radius is None else float(max_radius), jnp.float64)
    return _refine_jit(
        model,
        U,
        Y,
        mask,
        x0,
        max_radius=radius,
        regularisation=jnp.asarray(float(regularisation), jnp.float64),
        fit=fit,
        constrained=constrained,
        normalise=bool(normalise),
        solver=solver,
        max_steps=max_steps,
        rtol=float(rtol),
        atol=float(atol),
        ftol=float(ftol),
        throw=bool(throw),
    )
