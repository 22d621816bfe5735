"""The one place locojax touches jaxopt.

jaxopt is unmaintained and warns at import (style.md practice 7). Everything locojax
uses from it is wrapped here, so the optimiser can be swapped for optax/optimistix
without touching callers. Only jaxopt's own deprecation warning is filtered.
"""

import warnings
from collections.abc import Callable
from typing import Any

with warnings.catch_warnings():
    # jaxopt/__init__.py: "JAXopt is no longer maintained." -- expected, not actionable here.
    warnings.filterwarnings("ignore", message="JAXopt is no longer maintained", category=DeprecationWarning)
    import jaxopt as _jaxopt


def projected_gradient(
    fun: Callable[..., Any],
    projection: Callable[[Any, Any], Any],
    init_params: Any,
    hyperparams_proj: Any = None,
    *,
    maxiter: int,
    tol: float,
    acceleration: bool = True,
    maxls: int = 20,
) -> tuple[Any, Any]:
    """Minimise ``fun(params)`` over a set given by its Euclidean ``projection``.

    A thin wrapper on ``jaxopt.ProjectedGradient`` (proximal gradient with the
    indicator of the set as the non-smooth term; FISTA acceleration of Beck &
    Teboulle 2009 when ``acceleration``; backtracking line search on the
    step size, so no Lipschitz constant is needed). Runs as a ``lax.while_loop``:
    jit-compatible, the iteration count is a traced value. Implicit
    differentiation is switched off (the sets used here make it ill-posed at
    the boundary); differentiate through the returned ``params`` only when the
    caller knows the solution is interior.

    Returns ``(params, num_iterations)``.
    """
    solver = _jaxopt.ProjectedGradient(
        fun=fun,
        projection=projection,
        maxiter=maxiter,
        tol=tol,
        acceleration=acceleration,
        maxls=maxls,
        implicit_diff=False,
        jit=True,
    )
    params, state = solver.run(init_params, hyperparams_proj)
    return params, state.iter_num
