"""The covariance of the P-form filters (EKF, CKF), stored compressed around the robot: the
local-area ("compressed") filter of Guivant & Nebot (2001, "Optimization of the simultaneous
localization and map-building algorithm for real-time implementation", IEEE T-RA 17(3)).

Why: a frame's joint update is a rank-2m downdate P -= M M^T, O(n^2) over the whole map
although it only observes a dozen landmarks near the robot. While every observed landmark lies
in a local area A (the pose and some landmarks; B is the rest), the filter needs P only as
P_AA, and the rest follows exactly from a few small matrices fixed at the last write-back
("flush"), when P0 and x0 were the state and A0 the area:
    P_AB = phi Z^T,   P_BB = P0_BB - Z psi Z^T,   Z = P0[B, A0]   (phi: n_A x r, psi: r x r).
Each operation then costs O(n_A^2) on P (plus O(n r) on the mean, which is kept whole):
- prediction: the pose rows of P_AA and phi are multiplied by F;
- update, M = P[:, act] C (C = H^T L^-T, S = L L^T), w = L^-1 innovation:
  M_A = P_AA[:, act] C, U = phi[act]^T C; x_A += M_A w, x_B += Z U w, psi += U U^T,
  phi -= M_A U^T, P_AA -= M_A M_A^T;
- new landmark (it joins A): rows G P_AA[pose, :] of P_AA and G phi[pose] of phi.
A landmark b of B about to be observed is admitted into A exactly, without a flush: its block
of P_AA is phi Z_b^T and P0_bb - Z_b psi Z_b^T, and the basis grows by P0's columns b (Z gains
P0[B, b], phi the row [-Z_b psi, I] for b and zero columns elsewhere, psi zero rows and columns).
A flush writes P_AB, P_BB and P_AA back into the dense P (O(n^2 r)); it happens only when the
area has grown past its limit or something needs P outside it, and the next area is the
`local_landmarks` landmarks nearest the pose estimate, plus the ones about to be observed.

The store with no area (`local_landmarks=None`, or a map no larger than it) is the dense filter
itself: then A is everything, r = 0, and every operation above is the plain dense one. P stays
exactly symmetric: the dense and the local parts are downdated by `subtract_gram`, every other
block write mirrors its transpose, and the flush takes Z psi Z^T off as a Gram product of a
factor of psi (psi = sum U U^T is PSD; its rounding-level negative eigenvalues are dropped).

Measured (simulated building, seed 0, 3355 steps, n = 963, ~12 observations a frame; EKF,
OPENBLAS_NUM_THREADS=1, 2-core development machine): dense 7.2 s; flushing on every observation
outside the area, as Guivant & Nebot do, flushes every 11 steps at best (K = 64 landmarks, 4.2 s);
with admissions (GROWTH = 2) K = 16 / 24 / 32 / 48 / 64 take 2.7 / 2.8 / 2.6 / 3.0 / 3.3 s and
flush every 28 / 68 / 108 / 177 / 258 steps (GROWTH 1.5 or 3 at K = 32: 2.8, 2.9 s). What
remains per step is mostly the models, the Huber weights and Python, common to both forms.
"""

from __future__ import annotations

import numpy as np

from estimators.square_buffer import SquareBuffer, subtract_gram

POSE = np.arange(3)
# The area may grow by admissions (and new landmarks) to this many times the size it is chosen
# with before a flush resets it (measured: see the module docstring).
GROWTH = 2


def local_landmarks_parameter(value: int | None, owner: str) -> int | None:
    """The validated `local_landmarks` parameter (a positive int, or None for the dense filter)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise ValueError(f"{owner} local_landmarks: expected a positive int or None, got {value!r}")
    return value


def nearest_area(x: np.ndarray, k: int, required: np.ndarray) -> np.ndarray:
    """The state indices of a local area: the pose, the k landmarks whose means lie nearest the
    pose mean and the landmarks in `required` (state indices), pose first, then in state order."""
    positions = x[3:].reshape(-1, 2)
    d2 = np.sum((positions - x[:2]) ** 2, axis=1)
    near = np.argpartition(d2, k)[:k] if k < d2.shape[0] else np.arange(d2.shape[0])
    landmarks = np.union1d(near, (required[required >= 3] - 3) // 2)
    return np.concatenate([POSE, (3 + 2 * landmarks[:, None] + np.arange(2)).ravel()])


def _symmetric(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)


class LocalCovariance:
    """The n x n covariance of [pose, landmarks], kept as P_AA plus the compressed rest.

    local_landmarks: the landmarks an area holds when it is chosen (None: no area, dense);
    capacity: the state size the dense buffer starts with. `flushes` counts write-backs,
    `admissions` the landmarks admitted into an open area without a flush.
    """

    def __init__(self, cov: np.ndarray, capacity: int, local_landmarks: int | None) -> None:
        self.local_landmarks = local_landmarks
        self.flushes = 0
        self.admissions = 0
        self._dense(SquareBuffer(cov, capacity))

    def _dense(self, buffer: SquareBuffer) -> None:
        """Make `buffer` the whole covariance with no area (A = everything, r = 0)."""
        n = buffer.matrix.shape[0]
        self._aa = buffer  # P_AA
        self._p0: SquareBuffer | None = None  # P0 while an area is open
        self._area = np.arange(n)  # the state index of each row of P_AA
        self._local = np.arange(n)  # the row of P_AA of each state index, -1 in B
        self._phi = np.zeros((n, 0))
        self._psi = np.zeros((0, 0))
        self._z = np.zeros((0, 0))  # P0[:, A0 and the admitted], zero in the rows of A

    @property
    def n(self) -> int:
        return self._local.shape[0]

    @property
    def compressed(self) -> bool:
        """Whether an area smaller than the state is open."""
        return self._p0 is not None

    # -- reading --------------------------------------------------------------------------------
    def full(self) -> np.ndarray:
        """The whole covariance (a view of the dense buffer: a write is honoured, since the next
        area is taken from it; it is stale once the filter moves on)."""
        self.flush()
        return self._aa.matrix

    def block(self, indices: np.ndarray) -> np.ndarray:
        """P[indices][:, indices] (a copy); outside the area, after a flush."""
        rows = self._local[indices]
        if np.any(rows < 0):
            self.flush()
            rows = indices
        return self._aa.matrix[np.ix_(rows, rows)]

    # -- the area -------------------------------------------------------------------------------
    def focus(self, indices: np.ndarray, x: np.ndarray) -> None:
        """Cover the state indices an update is about to touch: admit them into the open area
        while it stays within its limit, else flush and open the area `nearest_area` chooses
        (with the dense store this does nothing)."""
        k = self.local_landmarks
        if k is None or (self.n - 3) // 2 <= k:
            return
        missing = 2 * np.unique((indices[self._local[indices] < 0] - 1) // 2) + 1  # landmark offsets
        if not self.compressed or self._area.shape[0] + 2 * missing.shape[0] > GROWTH * (3 + 2 * k):
            self.flush()
            self._open(nearest_area(x, k, indices))
        else:
            for i in missing:
                self._admit(np.arange(i, i + 2))

    def _open(self, area: np.ndarray) -> None:
        p0 = self._aa.matrix
        self._p0 = self._aa
        self._aa = SquareBuffer(p0[np.ix_(area, area)], 2 * area.shape[0])
        self._area = area
        self._local = np.full(self.n, -1)
        self._local[area] = np.arange(area.shape[0])
        self._z = p0[:, area]
        self._z[area] = 0.0
        self._phi = np.eye(area.shape[0])
        self._psi = np.zeros((area.shape[0], area.shape[0]))

    def _admit(self, b: np.ndarray) -> None:
        z_b = self._z[b]
        cross = self._phi @ z_b.T  # P_Ab
        p_bb = self._p0.matrix[np.ix_(b, b)] - z_b @ self._psi @ z_b.T
        rows = self._area.shape[0]
        self._grow_area(b, cross.T, p_bb)
        self._phi = np.block([[self._phi, np.zeros((rows, 2))], [-z_b @ self._psi, np.eye(2)]])
        self._psi = np.pad(self._psi, ((0, 2), (0, 2)))
        self._z = np.hstack([self._z, self._p0.matrix[:, b]])
        self._z[self._area[self._area < self._z.shape[0]]] = 0.0
        self.admissions += 1

    def _grow_area(self, indices: np.ndarray, cross: np.ndarray, own: np.ndarray) -> None:
        """Add two state indices to the area: their rows `cross` of P_AA and block `own`."""
        rows = self._area.shape[0]
        a = self._aa.grow(2)
        a[rows:, :rows] = cross
        a[:rows, rows:] = cross.T
        a[rows:, rows:] = _symmetric(own)
        self._area = np.concatenate([self._area, indices])
        self._local[indices] = [rows, rows + 1]

    def flush(self) -> None:
        """Write the area and the compressed rest back into the dense P and close the area."""
        if self._p0 is None:
            return
        n0 = self._p0.matrix.shape[0]
        full = self._p0.grow(self.n - n0)
        vals, vecs = np.linalg.eigh(self._psi)
        keep = vals > 0.0
        factor = np.zeros((self.n, int(keep.sum())))
        factor[:n0] = self._z @ (vecs[:, keep] * np.sqrt(vals[keep]))
        subtract_gram(full, factor)
        rest = np.flatnonzero(self._local < 0)
        cross = self._phi @ self._z[rest].T
        full[np.ix_(self._area, rest)] = cross
        full[np.ix_(rest, self._area)] = cross.T
        full[np.ix_(self._area, self._area)] = self._aa.matrix
        self._dense(self._p0)
        self.flushes += 1

    # -- the filter's operations -------------------------------------------------------------
    def transform_pose(self, f: np.ndarray, p_pp: np.ndarray) -> None:
        """A prediction: the pose block becomes p_pp, the pose rows of the rest are multiplied
        by f (3 x 3)."""
        a = self._aa.matrix
        a[:3, :3] = _symmetric(p_pp)
        cross = f @ a[:3, 3:]
        a[:3, 3:] = cross
        a[3:, :3] = cross.T
        self._phi[:3] = f @ self._phi[:3]

    def downdate(self, active: np.ndarray, c: np.ndarray, w: np.ndarray, x: np.ndarray) -> None:
        """A Kalman update: x += M w and P -= M M^T, in place, for M = P[:, active] c."""
        rows = self._local[active]
        if np.any(rows < 0):
            self.flush()
            rows = active
        a = self._aa.matrix
        m = a[:, rows] @ c
        u = self._phi[rows].T @ c
        x[self._area] += m @ w
        if self.compressed:
            x[: self._z.shape[0]] += self._z @ (u @ w)  # x_B; the rows of A in Z are zero
            self._psi += u @ u.T
            self._phi -= m @ u.T
        subtract_gram(a, m)

    def append(self, g: np.ndarray, p_ll: np.ndarray) -> None:
        """A new landmark at state indices n, n + 1 with rows g P[pose, :] (g is 2 x 3) and its
        own block p_ll."""
        n = self.n
        self._local = np.concatenate([self._local, [-1, -1]])
        cross = g @ self._aa.matrix[:3]
        self._grow_area(np.arange(n, n + 2), cross, p_ll)
        self._phi = np.vstack([self._phi, g @ self._phi[:3]])
