"""The square-root factor of the SRCKF (P = S S^T), stored so that a frame's update works on a
local area of it: the factor's counterpart of `estimators.local_area`, exact.

Why: the SRCKF's update of a frame is S <- S Omega with Omega - I of rank 3 + 2m (m
observations), O(n^2 2m) over the whole n x n factor although the frame observes a dozen
landmarks near the robot. But the columns of S are arbitrary: S Theta is a square root of P
too, for any orthogonal Theta. So the store orders them such that the rows of a local area A
(the pose and some landmarks; B is the rest) are zero outside the first d "active" columns:
    I1: columns 0..2 are zero outside the pose rows (the filter's invariant, `estimators.srckf`);
    I2: S[A, d:] = 0 exactly.
Every operation that reads only rows of A then right-multiplies S by a transform acting on the
first d columns, so it needs only the n x d block S[:, :d] (`active`); the rows of B change too,
exactly, through their own first d columns: nothing is deferred, and any row of S (any
marginal) can be read at any time.
- prediction (the pose rows only) and update (pose and observed landmarks, all in A): O(n d 2m)
  instead of O(n^2 2m);
- a new landmark joins A: S grows by two rows and columns, and the new columns are put at d,
  d + 1 by moving the columns there (zero in A) to the end (`append`), O(n);
- admission (`focus`) of landmarks about to be observed that are not in A: their rows' part in
  the columns [d, n) is concentrated into the next few columns by one block of Householder
  reflections applied to every row (compact WY form, I - V T V^T), O(n (n - d) 2j) for j
  landmarks admitted at once;
- shrink (`focus`, the area has grown past GROWTH times the size it is chosen with): the new
  area A' (the pose, the `local_landmarks` landmarks of A nearest the pose estimate and those of
  A the update needs) has |A'| rows, so its block S[A', 3:d] has rank <= |A'|; the orthogonal
  factor of a QR of its transpose (again Householder reflections, applied at once) rotates the
  columns [3, d) of every row so that A' lives in the first d' = 3 + |A'| columns,
  O(n d |A'|). The landmarks still missing are then admitted.
- the rows of B owe the update's transform rather than take it at once (`defer`): what a frame
  does to them is S_B[:, :d] <- S_B[:, :d] Omega_d (Omega_d = I + Q (U - I) Q^T on the first d
  columns), and all the filter needs of them meanwhile is the mean's change x_B += S_B Q g, a
  matrix-vector product. So the store keeps M, the product of the Omega_d owed since the rows of
  B were last settled (d x d, O(d^2 m) a frame), and settles them (S_B[:, :d] M, O(n d^2)) only
  when the area changes (`_shrink`; an admitted row settles alone) or a row of B is read: a frame
  then costs O(n_A d m + n d + d^2 m) instead of O(n d m). M keeps Omega's block-triangular
  shape (M[3:, :3] = 0), so the settled rows keep I1.
The area is chosen and grown as the P-form filters' (`estimators.local_area`: `nearest_area`,
GROWTH); restricting the next area to the landmarks of the current one saves admitting the
others. With no area (`local_landmarks=None`, or a map no larger than it) A is everything and
d = n: the plain dense factor, operation for operation.

Measured (simulated building, seed 0, 3355 steps, final n = 951, ~11 observations a frame;
OPENBLAS_NUM_THREADS=1, the 2-core development machine, medians of 3 runs in one process): dense
12.4 s, of which ~9 s in the update; with the area but every row updated at once (no `defer`),
local_landmarks = 16 / 24 / 32 / 48 took 5.2 / 5.0 / 5.6 / 5.9 s (120 / 49 / 31 / 20 shrinks,
770 / 638 / 575 / 556 landmarks admitted); with `defer` 16 / 24 / 32 take 5.1 / 4.8 / 5.2 s
against the EKF's 2.3 s (48 / 64 / 96: slower, M's O(d^2 m) grows), so 32 stays, the CKF's.
What remains at 32, of ~5 s: admissions ~0.9 s (memory-bound passes over S[:, d:]), the
update and `defer` ~0.8 s, the rest the models, QRs and Python the CKF has too.
"""

from __future__ import annotations

import numpy as np

from estimators.local_area import GROWTH, nearest_area
from estimators.square_buffer import SquareBuffer, add_product


class LocalFactor:
    """An n x n square root S of the covariance (rows in the state's layout, columns arbitrary)
    whose area rows are zero outside its first `d` columns.

    local_landmarks: the landmarks an area holds when it is chosen (None: no area, dense);
    capacity: the state size the buffer starts with. `admissions` counts the landmarks admitted
    into the area, `shrinks` the times the area was chosen anew.
    """

    def __init__(self, s: np.ndarray, capacity: int, local_landmarks: int | None) -> None:
        self.local_landmarks = local_landmarks
        self._s = SquareBuffer(s, capacity)
        n = s.shape[0]
        self.d = n  # the active columns [0, d)
        self.in_area = np.ones(n, dtype=bool)  # by state index
        self.admissions = 0
        self.shrinks = 0
        self._owed: np.ndarray | None = None  # M, d x d: the transform the rows outside the area owe

    @property
    def matrix(self) -> np.ndarray:
        """S as stored, n x n (a view): the rows outside the area may still owe a transform of
        their first d columns (`settle` pays it)."""
        return self._s.matrix

    @property
    def area_rows(self) -> np.ndarray:
        """The state indices of the area, in state order (pose first)."""
        return np.flatnonzero(self.in_area)

    def settle(self, rows: np.ndarray | None = None) -> None:
        """Apply the owed transform to `rows` outside the area (all of them if None)."""
        if self._owed is None:
            return
        s = self._s.matrix
        if rows is None:
            rows = np.flatnonzero(~self.in_area)
            s[rows, : self.d] = s[rows, : self.d] @ self._owed
            self._owed = None
        else:
            s[rows, : self.d] = s[rows, : self.d] @ self._owed

    def defer(self, q_o: np.ndarray, u: np.ndarray, g: np.ndarray, x: np.ndarray) -> None:
        """The rows outside the area's share of an update S <- S Omega_d (Omega_d = I + Q u Q^T,
        Q = [e_0, e_1, e_2, q_o] on the first d columns, u = U - I): their mean moves now,
        x_B += S_B Q g, their factor owes Omega_d."""
        outside = ~self.in_area
        if not outside.any():
            return
        d = self.d
        owed = np.eye(d) if self._owed is None else self._owed
        qg = np.concatenate([g[:3], q_o @ g[3:]])
        x[outside] += (self._s.matrix[:, :d] @ (owed @ qg))[outside]
        mq = np.hstack([owed[:, :3], owed[:, 3:] @ q_o])  # M Q
        change = mq @ u
        owed[:, :3] += change[:, :3]
        owed[:, 3:] += change[:, 3:] @ q_o.T
        self._owed = owed

    def _widen_owed(self, extra: int) -> None:
        """The owed transform over `extra` new active columns, where the rows outside are current."""
        if self._owed is not None:
            self._owed = np.pad(self._owed, ((0, extra), (0, extra)))
            self._owed[-extra:, -extra:] = np.eye(extra)

    @property
    def active(self) -> np.ndarray:
        """S[:, :d] (a view): the only columns an operation on the area's rows touches."""
        return self._s.matrix[:, : self.d]

    @property
    def n(self) -> int:
        return self.in_area.shape[0]

    def rows(self, indices: np.ndarray) -> np.ndarray:
        """S[indices] as far as they are nonzero (a view or copy): P[indices][:, indices] is its
        Gram matrix."""
        s = self._s.matrix
        if self.in_area[indices].all():
            return s[indices, : self.d]
        self.settle()
        return s[indices]

    # -- the area -------------------------------------------------------------------------------
    def focus(self, indices: np.ndarray, x: np.ndarray) -> None:
        """Bring the state indices an update is about to touch into the area: admit them while
        it stays within its limit, else shrink it first (`nearest_area` over its landmarks, with
        the indices it holds) and then admit (with no area this does nothing)."""
        k = self.local_landmarks
        if k is None or (self.n - 3) // 2 <= k:
            return
        inside = self.in_area[indices]
        missing = indices[~inside]
        if self.d + missing.shape[0] > GROWTH * (3 + 2 * k):
            self._shrink(indices[inside], x, k)
        if missing.shape[0]:
            self._admit(missing)

    def _shrink(self, required: np.ndarray, x: np.ndarray, k: int) -> None:
        self.settle()  # the rotation below and the rows leaving the area need every row current
        area = np.flatnonzero(self.in_area)  # pose first, in state order: laid out as x
        keep = area[nearest_area(x[area], k, np.searchsorted(area, required))]
        if 3 + keep.shape[0] < self.d:
            self.d = 3 + self._concentrate(keep, 3, self.d)
        self.in_area[:] = False
        self.in_area[keep] = True
        self.shrinks += 1

    def _admit(self, rows: np.ndarray) -> None:
        """Add `rows` (not in the area) and the columns they need to the area."""
        self.settle(rows)  # they join the area: current from now on (the columns right of d owe nothing)
        if self.d < self.n:
            added = self._concentrate(rows, self.d, self.n)
            self.d += added
            self._widen_owed(added)
        self.in_area[rows] = True
        self.admissions += rows.shape[0] // 2

    def _concentrate(self, rows: np.ndarray, start: int, stop: int) -> int:
        """Rotate the columns [start, stop) of every row of S so that `rows` are zero in them
        right of the first r (returned): by the Householder reflections H_1 ... H_r of a QR of
        S[rows, start:stop]^T, applied at once as I - V T V^T (S[rows, start:stop] H_1 ... H_r
        = R^T, lower trapezoidal), O(n (stop - start) r)."""
        s = self._s.matrix
        h, tau = np.linalg.qr(s[rows, start:stop].T, mode="raw")  # h^T: R and the vectors
        r = tau.shape[0]
        v = np.triu(h[:r], 1).T  # (stop - start) x r, v_i = e_i + h[i, i+1:]
        v[np.arange(r), np.arange(r)] = 1.0
        gram = v.T @ v
        t = np.zeros((r, r))  # H_1 ... H_r = I - V T V^T, T upper triangular
        for i in range(r):
            t[:i, i] = -tau[i] * (t[:i, :i] @ gram[:i, i])
            t[i, i] = tau[i]
        block = s[:, start:stop]
        add_product(block, -(block @ v) @ t, v)
        s[rows, start + r : stop] = 0.0  # rounding: R^T is zero right of column r
        return r

    # -- growing --------------------------------------------------------------------------------
    def append(self) -> int:
        """Two zero rows and columns for a new landmark, which joins the area: the new columns
        are the active columns c, c + 1 (returned; the old d), the new rows are n, n + 1."""
        n, c = self.n, self.d
        s = self._s.grow(2)
        if c < n:  # columns are arbitrary: move those of c, c + 1 that are old (zero in the
            moved = min(2, n - c)  # area) to the new columns that are not c, c + 1
            s[:n, n + 2 - moved :] = s[:n, c : c + moved]
            s[:n, c : c + moved] = 0.0
        self.d = c + 2
        self._widen_owed(2)
        self.in_area = np.concatenate([self.in_area, [True, True]])
        return c
