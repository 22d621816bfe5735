"""Shared test helpers: random systems, an independent numpy simulation, and a counter of
XLA compilations. Retraces are counted with ``eqx.debug.assert_max_traces`` /
``eqx.debug.get_num_traces`` (nothing else)."""

import jax
import numpy as np

import locojax


def random_system(rng, n, m, p, radius=(0.5, 0.95)):
    """Random stable MIMO system: a random A rescaled to a random spectral radius in ``radius``."""
    A = rng.standard_normal((n, n))
    A *= rng.uniform(*radius) / np.max(np.abs(np.linalg.eigvals(A)))
    return locojax.StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)))


def simulate_np(model, u, x0=None):
    """Independent numpy reference of the state recursion x+ = A x + B u, y = C x + D u."""
    A, B, C, D = (np.asarray(a) for a in (model.A, model.B, model.C, model.D))
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    y = np.empty((u.shape[0], C.shape[0]))
    for t in range(u.shape[0]):
        y[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return y


class CompileCounter:
    """Names of the XLA compilations (jax.monitoring's backend-compile events) made inside
    ``with counter:``. One instance per test module: listeners cannot be unregistered
    selectively in every JAX version, so the listener stays and is switched on and off."""

    def __init__(self):
        self.names = []
        self.active = False
        jax.monitoring.register_event_duration_secs_listener(self._on_event)

    def _on_event(self, event, duration, **kw):
        if self.active and event == "/jax/core/compile/backend_compile_duration":
            self.names.append(kw.get("fun_name", "?"))

    def __enter__(self):
        self.names, self.active = [], True
        return self

    def __exit__(self, *exc):
        self.active = False
