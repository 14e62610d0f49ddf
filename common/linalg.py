"""Small dense solves and inverses at the cost of the arithmetic, for the 1 kHz path.

``np.linalg.solve`` spends about 3 of its 5 µs on a 6×6 in its Python wrapper: type checks, array
wrapping and an error-state context. :func:`solve` and :func:`inv` call the same LAPACK kernels (``gesv``,
through numpy's own gufuncs) directly, so their results are bit-identical to ``np.linalg``'s.
"""

from __future__ import annotations

import numpy as np
from numpy.linalg import _umath_linalg


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with ``a x = b``: a float64, shape (n, n); b float64, shape (n,) or (n, k).

    For matrices that cannot be singular (regularised or positive definite): a singular ``a`` gives
    NaN and a RuntimeWarning, not ``LinAlgError``."""
    return (_umath_linalg.solve1 if b.ndim == 1 else _umath_linalg.solve)(a, b, signature="dd->d")


def inv(a: np.ndarray) -> np.ndarray:
    """``a⁻¹`` of a float64 ``a``, shape (n, n), by the kernel ``np.linalg.inv`` calls (bit-identical), for a
    matrix that cannot be singular (an inertia): a singular ``a`` gives NaN, not ``LinAlgError``."""
    return _umath_linalg.inv(a, signature="d->d")
