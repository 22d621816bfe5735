"""locojax: differentiable system identification in JAX, and walking synthesis built on it.

Time-series convention: every signal is a time-major array, ``(time, channels)``.
Identification runs in float64 (``jax_enable_x64`` is switched on at import);
synthesis may run in float32.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._statespace import StateSpace as StateSpace
from ._statespace import markov_parameters as markov_parameters
from ._statespace import simulate as simulate

# -- exports added by each module's owner below (one line per name) --

__version__ = "0.1.0"
