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

from . import metrics as metrics
from . import rotations as rotations
from . import io as io
from . import datasets as datasets
from ._ident import PoMoespResult as PoMoespResult
from ._ident import estimate_x0 as estimate_x0
from ._ident import po_moesp as po_moesp
from ._ident import sharded_hankel_gram as sharded_hankel_gram
from ._stability import StableLstsqResult as StableLstsqResult
from ._stability import stable_lstsq as stable_lstsq
from ._refine import RefineResult as RefineResult
from ._refine import refine as refine


def __getattr__(name: str):
    # `locojax.locomotion` is imported on first use: `import locojax` stays light.
    if name == "locomotion":
        import importlib

        return importlib.import_module(".locomotion", __name__)
    raise AttributeError(f"module 'locojax' has no attribute {name!r}")


__version__ = "0.1.0"
