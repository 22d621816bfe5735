"""Subspace identification: PO-MOESP on one or many experiments and initial states.

`_hankel` builds the Gram matrix of the block-Hankel data from lagged correlations,
`_po_moesp` factors it and recovers (A, B, C, D), `_x0` estimates initial states.
"""

from ._po_moesp import PoMoespResult as PoMoespResult
from ._po_moesp import po_moesp as po_moesp
from ._x0 import estimate_x0 as estimate_x0
from ._sharded import sharded_hankel_gram as sharded_hankel_gram
