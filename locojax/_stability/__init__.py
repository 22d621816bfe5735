"""Least squares under a spectral-radius bound, with a Lyapunov (Stein) certificate.

`_lstsq` is the entry point and the Lyapunov-form projected gradient, `_sqp` the
sequential quadratic program on the eigenvalue moduli, `_jaxopt` the only module that
imports jaxopt.
"""

from ._lstsq import StableLstsqResult as StableLstsqResult
from ._lstsq import stable_lstsq as stable_lstsq
