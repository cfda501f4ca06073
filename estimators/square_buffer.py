"""A square matrix that grows by whole rows and columns, as the cubature filters' covariance
(or its square-root factor) does when a landmark is added.

The matrix is a view into a buffer whose capacity doubles, so adding two rows and columns costs
O(n) amortised instead of an O(n^2) reallocation each time.
"""

from __future__ import annotations

import numpy as np


class SquareBuffer:
    """An n x n matrix (`matrix`, a view) with room to grow."""

    def __init__(self, initial: np.ndarray, capacity: int) -> None:
        n = initial.shape[0]
        self._buffer = np.zeros((max(n, capacity), max(n, capacity)))
        self._buffer[:n, :n] = initial
        self.matrix = self._buffer[:n, :n]

    def grow(self, extra: int) -> np.ndarray:
        """Add `extra` zero rows and columns; return the enlarged matrix."""
        n = self.matrix.shape[0]
        size = n + extra
        if size > self._buffer.shape[0]:
            buffer = np.zeros((2 * size, 2 * size))
            buffer[:n, :n] = self.matrix
            self._buffer = buffer
        self.matrix = self._buffer[:size, :size]
        self.matrix[n:, :] = 0.0
        self.matrix[:, n:] = 0.0
        return self.matrix


def state_capacity(landmarks: int, owner: str) -> int:
    """The state size a filter's buffer starts with for `landmarks` landmarks (validated)."""
    if isinstance(landmarks, bool) or not isinstance(landmarks, int) or landmarks < 1:
        raise ValueError(f"{owner} initial_capacity: expected a positive int, got {landmarks!r}")
    return 3 + 2 * landmarks


def add_product(target: np.ndarray, a: np.ndarray, b: np.ndarray, rows: int = 256) -> None:
    """target += a @ b^T in blocks of rows: a low-rank change of an n x n matrix in O(n^2)
    without an n x n temporary (which would cost a fresh allocation per update)."""
    for i in range(0, target.shape[0], rows):
        target[i : i + rows] += a[i : i + rows] @ b.T


def subtract_gram(target: np.ndarray, g: np.ndarray, rows: int = 64) -> None:
    """target -= g @ g^T for a symmetric target, in place, keeping it exactly symmetric, in one
    pass over the lower triangle: each block of rows left of the diagonal is updated and
    mirrored, and each diagonal block takes off the symmetrised (d + d^T) / 2 of its product,
    so rounding cannot make target[i, j] and target[j, i] differ (no n x n temporary either).
    Blocks of 64 rows keep the mirrored copy in cache: 2.0 ms against 2.9 ms with 256 for
    n = 1050 and rank 26 on the 2-core development machine."""
    n = target.shape[0]
    for i in range(0, n, rows):
        j = min(i + rows, n)
        gi = g[i:j]
        target[i:j, :i] -= gi @ g[:i].T
        target[:i, i:j] = target[i:j, :i].T
        d = gi @ gi.T
        target[i:j, i:j] -= 0.5 * (d + d.T)
