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
from . import metrics as metrics
from ._po_moesp import PoMoespResult as PoMoespResult
from ._po_moesp import po_moesp as po_moesp
from ._x0 import estimate_x0 as estimate_x0
from . import rotations as rotations
from ._stability import StableLstsqResult as StableLstsqResult
from ._stability import stable_lstsq as stable_lstsq
from ._refine import RefineResult as RefineResult
from ._refine import refine as refine
from . import io as io
from . import chains as chains

__version__ = "0.1.0"
