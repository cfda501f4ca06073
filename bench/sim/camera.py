"""The robot's camera: one pinhole model with its intrinsics and its mounting, in one place.

Table 1 of the paper fixes the image (320 x 240) and the horizontal field of view (+-75 deg);
square pixels then give fx = fy = 160 / tan(75 deg) = 42.9 px and a vertical field of view of
+-70.3 deg. At that focal length a 0.2 m circle is tiny, and a pinhole stretches the image
towards its edges (d pixel / d angle = f / cos^2), so the camera is mounted low and tilted far
down: 0.8 m above the floor, 0.2 m ahead of the robot centre, optical axis 68 deg below the
horizontal. The horizon then lies 14 rows below the top edge, where the stretch is largest, and
a circle 4 m ahead still spans about 1.4 x 3.8 px (a level camera would give 0.2 x 2 px). The
floor right under and behind the robot falls into the bottom rows; the renderer draws the
robot's own body there. Circles are seen out to the 12 m sensor range only where their pixels
allow: the range actually reached is measured in results/filters.md.

Frames: robot x forward, y left, z up (origin on the floor under the robot centre); camera
x right, y down, z along the optical axis (OpenCV); pixel (u, v) = (column, row), with integer
coordinates at pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np


@dataclass(frozen=True)
class Camera:
    """A pinhole camera on the robot looking at the floor plane z = 0."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 150.0
    mount_height: float = 0.8  # m above the floor
    mount_forward: float = 0.2  # m ahead of the robot centre
    tilt_deg: float = 68.0  # optical axis below the horizontal
    max_range: float = 12.0  # m, the sensor range of Table 1

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise ValueError(f"Camera: image {self.width} x {self.height} is too small")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"Camera.hfov_deg: {self.hfov_deg} not in (0, 180)")
        if self.mount_height <= 0.0:
            raise ValueError(f"Camera.mount_height: {self.mount_height} must be > 0")

    @property
    def focal(self) -> float:
        """fx = fy in pixels (square pixels)."""
        return (self.width / 2.0) / np.tan(np.radians(self.hfov_deg / 2.0))

    @property
    def centre(self) -> tuple[float, float]:
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    @property
    def vfov_deg(self) -> float:
        return 2.0 * np.degrees(np.arctan((self.height / 2.0) / self.focal))

    @cached_property
    def K(self) -> np.ndarray:
        cx, cy = self.centre
        return np.array([[self.focal, 0.0, cx], [0.0, self.focal, cy], [0.0, 0.0, 1.0]])

    @cached_property
    def rotation(self) -> np.ndarray:
        """R such that a direction in the camera frame is R @ d in the robot frame."""
        t = np.radians(self.tilt_deg)
        c, s = np.cos(t), np.sin(t)
        x_cam = [0.0, -1.0, 0.0]
        y_cam = [-s, 0.0, -c]
        z_cam = [c, 0.0, -s]
        return np.array([x_cam, y_cam, z_cam]).T

    @property
    def position(self) -> np.ndarray:
        """The optical centre in the robot frame (m)."""
        return np.array([self.mount_forward, 0.0, self.mount_height])

    @cached_property
    def homography(self) -> np.ndarray:
        """H with pixel ~ H @ (x, y, 1) for a floor point (x, y) in the robot frame."""
        rt = self.rotation.T
        basis = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], -self.position])
        return self.K @ rt @ basis

    @cached_property
    def homography_inv(self) -> np.ndarray:
        return np.linalg.inv(self.homography)

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Unnormalised ray directions (N, 3) in the robot frame through pixels uv (N, 2)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        cx, cy = self.centre
        d_cam = np.column_stack([(uv[:, 0] - cx) / self.focal, (uv[:, 1] - cy) / self.focal,
                                 np.ones(len(uv))])
        return d_cam @ self.rotation.T

    def pixel_grid(self, stride: int = 1) -> np.ndarray:
        """Pixel centres (H * W / stride^2, 2) row by row; with stride s the centres of s x s
        blocks."""
        off = (stride - 1) / 2.0
        v, u = np.mgrid[0 : self.height : stride, 0 : self.width : stride].astype(float)
        return np.column_stack([u.ravel() + off, v.ravel() + off])

    def hides(self, floor_xy: np.ndarray) -> np.ndarray:
        """bool (N,): which floor points (N, 2, robot frame) the robot's body hides from the
        camera: all the floor behind the camera's foot point."""
        return floor_xy[:, 0] < self.mount_forward

    def floor_roi(self, max_range: float | None = None, margin_px: int = 7) -> np.ndarray:
        """bool (H, W): pixels that see the floor ahead of the robot's body, at least margin_px
        away from the body's edge, within max_range (default the sensor range) of the camera."""
        reach = self.max_range if max_range is None else max_range
        xy, down = self.backproject(self.pixel_grid())
        ahead = np.nan_to_num(xy) - self.position[:2]  # relative to the camera's foot point
        front = (down & ~self.hides(xy)).reshape(self.height, self.width).astype(np.uint8)
        if margin_px > 0:
            front = cv2.erode(front, np.ones((2 * margin_px + 1, 2 * margin_px + 1), np.uint8),
                              borderType=cv2.BORDER_CONSTANT, borderValue=1)
        near = (np.hypot(ahead[:, 0], ahead[:, 1]) <= reach).reshape(self.height, self.width)
        return front.astype(bool) & near

    def foot_range(self, xy: np.ndarray) -> np.ndarray:
        """The range (N,) of floor points xy (N, 2, robot frame) from the camera's foot point,
        the distance that sets how large a circle images."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        return np.hypot(xy[:, 0] - self.mount_forward, xy[:, 1])

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Floor points (N, 2) in the robot frame -> pixels (N, 2) and whether each lies in
        front of the camera and inside the image."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        p = np.column_stack([xy, np.ones(len(xy))]) @ self.homography.T
        depth = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = p[:, :2] / depth[:, None]
        inside = (
            (depth > 1e-9)
            & (uv[:, 0] >= -0.5)
            & (uv[:, 0] <= self.width - 0.5)
            & (uv[:, 1] >= -0.5)
            & (uv[:, 1] <= self.height - 0.5)
        )
        return uv, inside

    def backproject(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) -> floor points (N, 2) in the robot frame and whether the ray meets
        the floor at all (below the horizon). Points of rays that miss are NaN."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        q = np.column_stack([uv, np.ones(len(uv))]) @ self.homography_inv.T
        hits = self.rays(uv)[:, 2] < -1e-12
        xy = np.full((len(uv), 2), np.nan)
        xy[hits] = q[hits, :2] / q[hits, 2:3]
        return xy, hits

    def backproject_jacobian(self, uv: np.ndarray) -> np.ndarray:
        """d (floor x, y) / d (u, v): (N, 2, 2), for pixels below the horizon."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        a = self.homography_inv
        q = np.column_stack([uv, np.ones(len(uv))]) @ a.T
        w = q[:, 2][:, None, None]
        num = a[None, :2, :2] * w - q[:, :2, None] * a[None, 2:3, :2]
        return num / w**2

    def backproject_covariance(self, uv: np.ndarray, pixel_cov: np.ndarray) -> np.ndarray:
        """The 2x2 covariance (N, 2, 2) of floor points in the robot frame, from the pixel
        covariance (2, 2) or (N, 2, 2) propagated through the back-projection's Jacobian."""
        j = self.backproject_jacobian(uv)
        cov = j @ np.asarray(pixel_cov, float) @ np.swapaxes(j, 1, 2)
        return 0.5 * (cov + np.swapaxes(cov, 1, 2))

    def circle_images(self, xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The image ellipses of floor circles of `radius` centred at xy (N, 2, robot frame):
        their centres (N, 2) px, semi-axes (N, 2) px (major, minor) and the angle (N,) of the
        major axis from the u axis. Exact: the floor conic through the homography. NaN where
        the circle is not wholly in front of the camera."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        n = len(xy)
        floor = np.zeros((n, 3, 3))
        floor[:, 0, 0] = floor[:, 1, 1] = 1.0
        floor[:, :2, 2] = floor[:, 2, :2] = -xy
        floor[:, 2, 2] = np.einsum("ni,ni->n", xy, xy) - radius**2
        h_inv = self.homography_inv
        conic = h_inv.T[None] @ floor @ h_inv[None]
        a, b = conic[:, :2, :2], conic[:, :2, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            centre = -np.linalg.solve(a, b[..., None])[..., 0]
            k = np.einsum("ni,nij,nj->n", centre, a, centre) - conic[:, 2, 2]
            w, vectors = np.linalg.eigh(a / k[:, None, None])
            axes = 1.0 / np.sqrt(w)  # ascending eigenvalues: major first
            angle = np.arctan2(vectors[:, 1, 0], vectors[:, 0, 0])
        bad = ~(np.all(np.isfinite(axes), axis=1) & (w[:, 0] > 0))
        centre[bad], axes[bad], angle[bad] = np.nan, np.nan, np.nan
        return centre, axes, angle

    def circle_centre_on_floor(self, centre_px: np.ndarray, radius: float, iterations: int = 4) -> np.ndarray:
        """The floor centres (N, 2, robot frame) of circles of known `radius` whose image
        ellipses are centred at centre_px (N, 2). The ellipse's centre is not the image of the
        circle's centre; their offset depends only on where the circle lies, so the image of
        the centre is found by fixed-point iteration from the ellipse's centre alone (a
        measured ellipse's axes are inflated by blur and pixels, its centre is not). NaN where
        a ray misses the floor."""
        centre_px = np.asarray(centre_px, float).reshape(-1, 2)
        target = centre_px.copy()
        xy = np.full_like(centre_px, np.nan)
        for _ in range(iterations):
            xy, _ = self.backproject(target)
            ellipse, _, _ = self.circle_images(xy, radius)
            image_of_centre, _ = self.project(xy)
            target = centre_px - (ellipse - image_of_centre)
        xy, _ = self.backproject(target)
        return xy

DEFAULT_CAMERA = Camera()
