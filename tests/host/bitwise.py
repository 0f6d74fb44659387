"""Bit-for-bit comparison of results, for the tests that hold compiled code to the Python it replaces."""

from __future__ import annotations

import numpy as np


def same_bits(a, b) -> bool:
    """The same shape, dtype and values; float64 compared by their bits (NaNs, -0.0 and all)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype == np.float64:
        return np.array_equal(a.view(np.uint64), b.view(np.uint64))
    return np.array_equal(a, b)
