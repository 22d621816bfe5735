"""A map over a batch that never batches LAPACK kernels on the CPU.

XLA's CPU runtime in jaxlib 0.10.2 can deadlock when two batched LAPACK kernels (QR, SVD,
eig, eigh, LU, Cholesky) run at once: each splits its batch over the intra-op thread pool
(``ParallelBatchMap``) and waits for work queued behind the other's (seen in gdb on a
2-core machine; ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`` avoids it for code that
cannot be changed). The library's own batched solves go through `lapack_map` instead of
``jax.vmap``: on the CPU it is ``lax.map``, a loop whose body sees one problem, so every
LAPACK call is unbatched; elsewhere it is ``jax.vmap``.
"""

import jax


def lapack_map(f, *xs):
    """``jax.vmap(f)(*xs)`` (leading axis of every leaf), as a sequential ``lax.map`` on
    the CPU. Same results; on the CPU the batch runs one problem after another."""
    if jax.default_backend() == "cpu":
        return jax.lax.map(lambda args: f(*args), xs)
    return jax.vmap(f)(*xs)
