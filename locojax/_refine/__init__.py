"""Refinement: the output-error problem of a state-space model, solved by
Levenberg-Marquardt on blocked sensitivities or by optimistix, within a stability bound.
"""

from ._refine import RefineResult as RefineResult
from ._refine import refine as refine
