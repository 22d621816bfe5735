"""The array namespace of some arrays: NumPy on the host, jax.numpy otherwise.

Feature extraction and rotation conversions are written once against ``xp`` and run
either way: on concrete NumPy arrays (one-off work on recorded trials of any length, no
XLA program compiled) or on JAX arrays and tracers (inside ``jit``, ``vmap``, ``grad``).
"""

import jax.numpy as jnp
import numpy as np


def namespace(*arrays):
    """``numpy`` if every argument is a NumPy array or a Python/NumPy scalar, else ``jax.numpy``."""
    if all(isinstance(a, (np.ndarray, np.generic, int, float)) for a in arrays):
        return np
    return jnp
