"""Row-wise dot products and norms of (m, k) arrays, the dense check's inner loop.

``np.einsum("ij,ij->i")`` sums each short row in one pass, about twice as fast on the check's
(thousands, 3) arrays as ``(a * b).sum(axis=1)`` or ``np.linalg.norm(a, axis=1)``, which build
the product array and then reduce along the short axis.
"""

from __future__ import annotations

import numpy as np


def row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(a * b).sum(axis=1)`` for (m, k) arrays."""
    return np.einsum("ij,ij->i", a, b)


def row_norm(a: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(a, axis=1)`` for an (m, k) array."""
    return np.sqrt(np.einsum("ij,ij->i", a, a))
