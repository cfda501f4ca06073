"""A joint (cross) bilateral filter on a bilateral grid (Paris and Durand 2009), in numpy.

`cv2.ximgproc` is not in opencv-python-headless, and the specular filter needs a joint
bilateral filter whose spatial sigma is a quarter of the image: a direct sum over such windows
costs O(sigma^2) a pixel, the grid costs O(1). Source pixels are splatted into cells
sigma_space wide in space and sigma_range wide in the guide, the grid is blurred by a
Gaussian of one cell and read back at query pixels by trilinear interpolation. The guide may
be circular (a hue). With no spatial sigma the filter is global: one cell spans the image,
and only the guide decides who averages with whom.

The geometry (which cell each source feeds, where each query reads) depends only on the
pixels and their guide values, so it is built once and `filter` may run many times, as an
iterative scheme needs.
"""

from __future__ import annotations

import numpy as np

_KERNEL = np.array([1.0, 4.0, 6.0, 4.0, 1.0], dtype=np.float32) / 16.0  # a Gaussian, sigma 1 cell
_PAD = 2  # cells around the image and the guide's range, so the blur loses no weight


class BilateralGrid:
    """The joint bilateral filter of data given at source pixels, read at query pixels.

    Pixels are flat indices into an image of `shape` (H, W), each with its guide value; the
    guide lies in [0, 1], or in [0, period) when `period` makes it circular. `sigma_space`
    is in pixels (None: global).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        sigma_space: float | None,
        sigma_range: float,
        sources: tuple[np.ndarray, np.ndarray],
        queries: tuple[np.ndarray, np.ndarray],
        *,
        period: float | None = None,
    ) -> None:
        if (sigma_space is not None and not sigma_space > 0) or not sigma_range > 0:
            raise ValueError(f"sigmas must be positive, got space {sigma_space}, range {sigma_range}")
        height, width = shape
        self.circular = period is not None
        if period is None:
            self.depth = int(np.ceil(1.0 / sigma_range)) + 1 + 2 * _PAD
            self._range = (np.float32(1.0 / sigma_range), _PAD)
        else:
            self.depth = max(int(np.ceil(period / sigma_range)), 1)
            self._range = (np.float32(self.depth / period), 0)
        if sigma_space is None:
            self._space = None
            self.rows = self.cols = 1
        else:
            self._space = np.float32(1.0 / sigma_space)
            self.rows = int(np.ceil((height - 1) / sigma_space)) + 1 + 2 * _PAD
            self.cols = int(np.ceil((width - 1) / sigma_space)) + 1 + 2 * _PAD
        self.width = width
        self.size = self.rows * self.cols * self.depth

        y, x, r = self._cells(*sources)
        self._splat = self._flat(np.rint(y).astype(np.intp), np.rint(x).astype(np.intp), np.rint(r).astype(np.intp))
        y, x, r = self._cells(*queries)
        y0, x0, r0 = (np.floor(v).astype(np.intp) for v in (y, x, r))
        ty, tx, tr = y - y0, x - x0, r - r0
        cell = (y0 * self.cols + x0) * self.depth
        low, high = self._range_index(r0), self._range_index(r0 + 1)
        steps = (0,) if self._space is None else (0, 1)
        corners, weights = [], []
        for dy in steps:
            for dx in steps:
                spatial = (ty if dy else 1 - ty) * (tx if dx else 1 - tx)
                offset = cell + (dy * self.cols + dx) * self.depth
                corners += [offset + low, offset + high]
                weights += [spatial * (1 - tr), spatial * tr]
        self._read = np.concatenate(corners)
        self._weight = np.stack(weights).astype(np.float32)

    def _cells(self, pixels: np.ndarray, guide: np.ndarray) -> tuple[np.ndarray, ...]:
        """Fractional grid coordinates (row, column, range) of flat pixel indices."""
        scale, offset = self._range
        r = guide.astype(np.float32) * scale + offset
        if self._space is None:
            zero = np.zeros(len(pixels), np.float32)
            return zero, zero, r
        y, x = np.divmod(pixels, self.width)
        return y.astype(np.float32) * self._space + _PAD, x.astype(np.float32) * self._space + _PAD, r

    def _range_index(self, rng: np.ndarray) -> np.ndarray:
        """Range cell index: wrapped when circular, clamped otherwise."""
        return rng % self.depth if self.circular else np.clip(rng, 0, self.depth - 1)

    def _flat(self, row: np.ndarray, col: np.ndarray, rng: np.ndarray) -> np.ndarray:
        """Flat grid index of cells."""
        return (row * self.cols + col) * self.depth + self._range_index(rng)

    def _blur(self, grid: np.ndarray) -> np.ndarray:
        axes = (2,) if self._space is None else (0, 1, 2)
        for axis in axes:
            widths = [(0, 0)] * 3
            widths[axis] = (2, 2)
            padded = np.pad(grid, widths, mode="wrap" if self.circular and axis == 2 else "constant")
            n = grid.shape[axis]
            window = [slice(None)] * 3
            grid = np.zeros_like(grid)
            for i, k in enumerate(_KERNEL):
                window[axis] = slice(i, i + n)
                grid += k * padded[tuple(window)]
        return grid.ravel()

    def _slice(self, grid: np.ndarray) -> np.ndarray:
        corners = np.take(grid, self._read).reshape(self._weight.shape)
        return np.einsum("kn,kn->n", self._weight, corners)

    def filter(self, data: np.ndarray, weight: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """The `weight`-ed joint bilateral average of `data` (both at the sources) at the
        queries; `fallback` (at the queries) where no weight reaches."""
        shape = (self.rows, self.cols, self.depth)
        total = np.bincount(self._splat, weights=weight, minlength=self.size).astype(np.float32)
        value = np.bincount(self._splat, weights=weight * data, minlength=self.size).astype(np.float32)
        total = self._slice(self._blur(total.reshape(shape)))
        value = self._slice(self._blur(value.reshape(shape)))
        reached = total > 1e-6
        return np.where(reached, value / np.where(reached, total, 1.0), fallback)
