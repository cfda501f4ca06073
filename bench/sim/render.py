"""What the robot's camera sees of a simulated floor, lit by the dichromatic reflection model.

I = m_d D + m_s L per pixel: D is the diffuse colour (a chromatic floor texture, black and white
circles of radius 0.10 m, walls, ceiling, the robot's own body), m_d the diffuse shading (ambient,
Lambertian ceiling lamps, sunlit patches near doors), m_s the specular term (a Blinn-Phong lobe
per ceiling lamp on the glossy floor, seen from each pixel's own view direction, and the sun's
glare on the sunlit patches) and L a white illuminant (the assumption maximum-chromaticity
specular removal makes). `light` >= 0 scales m_s: 0 none, 1 strong office light, 2 glare;
`exposure` scales everything. A lens's point-spread function (a Gaussian of sd `psf` px, 0 by
default: each pixel a box) blurs the light before the sensor; sensor noise is added after the
shading and the blur, then 8-bit quantisation.

Each frame also returns its ground truth: the diffuse image (the same frame without m_s, same
noise), the highlight mask (specular term above HIGHLIGHT_LEVEL) and the circles in view.

Speed comes from doing per camera what does not change per frame: every pixel's ray, its floor
point in the robot frame and its azimuth bin are computed once; per frame the floor points are
rotated into the world, the walls are cast once per azimuth bin (not per pixel), the smooth
shading terms are evaluated on a 4x coarser grid and upsampled, circles are anti-aliased (by
their pixel coverage) only inside their bounding boxes, and the noise is a slice of a pre-drawn
bank at a seeded offset. Walls run from the floor to the ceiling at lamp height; the robot's
body hides all floor behind the camera's foot point (the bottom rows of the image).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from bench.sim.camera import DEFAULT_CAMERA, Camera
from estimators.models import observe_many

HIGHLIGHT_LEVEL = 0.05  # specular term (fraction of full scale) above which a pixel is a highlight
NOISE_SIGMA = 0.01  # sensor noise, fraction of full scale (2.6 grey levels)
SHININESS = 120.0  # Blinn-Phong exponent of the glossy floor
LAMP_DIFFUSE = 0.45  # diffuse irradiance right under a lamp, on top of AMBIENT
LAMP_SPECULAR = 0.55  # peak specular term of one lamp at light = 1
AMBIENT = 0.45
WALL_SHADE = 0.75  # diffuse shading of walls and ceiling (uniform)
SUN_DIFFUSE = 0.9
SUN_SPECULAR = 0.35  # the sun's glare on a sunlit patch at light = 1
LAMP_REACH = 8.0  # m: lamps farther from the camera are not shaded (under 5 % of one below)
WALL_REACH = 25.0  # m: walls farther than this are not cast
FLOOR_COLOUR = np.array([0.52, 0.40, 0.27], np.float32)  # beige linoleum, not grey
WALL_COLOUR = np.array([0.78, 0.76, 0.70], np.float32)
SKIRTING_COLOUR = np.array([0.35, 0.33, 0.30], np.float32)
SKIRTING_HEIGHT = 0.08  # m
CEILING_COLOUR = np.array([0.88, 0.88, 0.86], np.float32)
ROBOT_COLOUR = np.array([0.12, 0.12, 0.13], np.float32)
CIRCLE_ALBEDO = {False: 0.04, True: 0.92}  # polarity True = white
TEXEL = 0.02  # m per floor texel (about a pixel's footprint right in front of the robot)
TILE = 256  # texels per side of the periodic floor texture (256 KB: stays in cache)
AZIMUTH_BINS = 1024
COARSE = 4  # stride of the shading grid


def _readonly(name: str, value, shape_tail: tuple[int, ...], dtype=float) -> np.ndarray:
    arr = np.array(value, dtype=dtype)
    if arr.size == 0:
        arr = arr.reshape((0,) + shape_tail)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        raise ValueError(f"World.{name}: expected shape (N, {', '.join(map(str, shape_tail))})"
                         f", got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"World.{name}: contains a non-finite number")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class World:
    """The floor a camera sees: circles, walls, lamps and sunlit patches (m, world frame).

    landmarks (N, 2) circle centres, polarity (N,) True = white, ids (N,) their ids (default
    0..N-1); walls (M, 2, 2) segments from the floor to the ceiling; lamps (K, 2) on the
    ceiling at lamp_height; sun (S, 3) sunlit discs (x, y, radius); texture_seed picks the
    floor texture.
    """

    landmarks: np.ndarray
    polarity: np.ndarray
    walls: np.ndarray
    lamps: np.ndarray
    sun: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ids: np.ndarray | None = None
    lamp_height: float = 3.0
    circle_radius: float = 0.10
    texture_seed: int = 0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "landmarks", _readonly("landmarks", self.landmarks, (2,)))
        n = len(self.landmarks)
        polarity = np.asarray(self.polarity, dtype=bool).reshape(-1)
        if polarity.shape != (n,):
            raise ValueError(f"World.polarity: expected {n} flags, got shape {polarity.shape}")
        polarity.setflags(write=False)
        set_(self, "polarity", polarity)
        ids = np.arange(n) if self.ids is None else np.asarray(self.ids).reshape(-1)
        if ids.shape != (n,) or ids.dtype.kind not in "iu" or len(set(ids.tolist())) != n:
            raise ValueError(f"World.ids: expected {n} distinct integers, got {self.ids!r}")
        ids.setflags(write=False)
        set_(self, "ids", ids)
        set_(self, "walls", _readonly("walls", self.walls, (2, 2)))
        set_(self, "lamps", _readonly("lamps", self.lamps, (2,)))
        set_(self, "sun", _readonly("sun", self.sun, (3,)))
        if self.lamp_height <= 0 or self.circle_radius <= 0:
            raise ValueError("World.lamp_height and World.circle_radius must be > 0")

    def digest(self) -> bytes:
        """Every number of the world, for configuration hashes."""
        parts = [self.landmarks, self.polarity, self.ids.astype(np.int64), self.walls,
                 self.lamps, self.sun,
                 np.array([self.lamp_height, self.circle_radius, self.texture_seed], float)]
        return b"".join(np.ascontiguousarray(p).tobytes() for p in parts)


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered frame and its ground truth.

    image, diffuse: uint8 (H, W, 3) RGB; highlight_mask: bool (H, W); floor: bool (H, W), the
    pixels that see the floor (not a wall, the ceiling or the robot); landmark_ids (V,) the
    circles whose centre is in view (inside the image, within the camera's range, not hidden
    by a wall or the robot) and landmark_px (V, 2) the image of each centre.
    """

    image: np.ndarray
    diffuse: np.ndarray
    highlight_mask: np.ndarray
    floor: np.ndarray
    landmark_ids: np.ndarray
    landmark_px: np.ndarray


def _periodic_noise(rng: np.random.Generator, sigma_m: float) -> np.ndarray:
    """Gaussian-filtered (sd sigma_m metres) white noise on the TILE x TILE torus, unit
    standard deviation."""
    sigma_texels = sigma_m / TEXEL
    white = rng.standard_normal((TILE, TILE))
    k = np.fft.fftfreq(TILE)
    gain = np.exp(-2.0 * (np.pi * sigma_texels) ** 2 * (k[:, None] ** 2 + k[None, :] ** 2))
    out = np.real(np.fft.ifft2(np.fft.fft2(white) * gain))
    return out / out.std()


@lru_cache(maxsize=8)
def floor_texture(seed: int) -> np.ndarray:
    """The periodic floor albedo (TILE * TILE, 3) float32: a beige base with albedo blotches,
    fine grain and a slight colour drift, so chromaticity varies but stays far from grey."""
    rng = np.random.default_rng(seed)
    albedo = 1.0 + 0.06 * _periodic_noise(rng, 0.08) + 0.03 * _periodic_noise(rng, 0.015)
    drift = 0.025 * np.stack([_periodic_noise(rng, 0.2) for _ in range(3)], axis=-1)
    tex = np.clip(albedo[..., None] * FLOOR_COLOUR + drift, 0.02, 1.0)
    return tex.reshape(-1, 3).astype(np.float32)


def _coverage(camera: Camera, uv: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """The fraction of each pixel uv (N, 2) covered by a floor disc (centres (N, 2), robot
    frame): the signed distance to the disc's edge at the pixel centre over its range across
    the pixel (the L1 norm of its pixel gradient, through the back-projection's Jacobian), as
    a linear ramp; exact for a straight edge under a linear map."""
    xy, hits = camera.backproject(uv)
    d = np.where(hits[:, None], xy - centre, 1e6)
    dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    grad = np.einsum("ni,nij->nj", d / dist[:, None], camera.backproject_jacobian(uv))
    spread = np.abs(grad).sum(axis=1)
    return np.clip(0.5 - (dist - radius) / np.maximum(spread, 1e-12), 0.0, 1.0)


def _packed(colour: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (..., 3) -> one uint32 per colour (RGBA bytes), for fast gathers."""
    rgb = np.clip(np.asarray(colour, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    alpha = np.zeros(rgb.shape[:-1] + (1,), np.uint8)
    return np.ascontiguousarray(np.concatenate([rgb, alpha], axis=-1)).view(np.uint32)[..., 0]


@lru_cache(maxsize=8)
def _packed_texture(seed: int) -> np.ndarray:
    return _packed(floor_texture(seed))


def _floor_points(camera: Camera, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether each pixel sees the floor, and where (robot frame; 0 where it does not)."""
    xy, hits = camera.backproject(uv)
    return hits, np.nan_to_num(xy)


class Renderer:
    """Per-camera precomputation; `render` draws a frame of any World from any pose."""

    def __init__(self, camera: Camera = DEFAULT_CAMERA, noise_seed: int = 0):
        self.camera = camera
        h, w = camera.height, camera.width
        self.shape = (h, w)
        cam = camera.position
        rays = camera.rays(camera.pixel_grid())
        floor_ray, floor_xy = _floor_points(camera, camera.pixel_grid())
        horiz = np.hypot(rays[:, 0], rays[:, 1])
        self.floor_x = floor_xy[:, 0].astype(np.float32)
        self.floor_y = floor_xy[:, 1].astype(np.float32)
        self.rho = np.where(floor_ray, np.hypot(*(floor_xy - cam[:2]).T), np.inf).astype(np.float32)
        self.slope = (rays[:, 2] / np.maximum(horiz, 1e-12)).astype(np.float32)
        az = np.arctan2(rays[:, 1], rays[:, 0])
        self.az_bin = ((az + np.pi) / (2 * np.pi) * AZIMUTH_BINS).astype(np.int64) % AZIMUTH_BINS
        self.bin_az = -np.pi + (np.arange(AZIMUTH_BINS) + 0.5) * (2 * np.pi / AZIMUTH_BINS)
        # the robot's body hides all floor behind the camera's own foot point
        self.body = floor_ray & camera.hides(floor_xy)
        self.body_idx = np.flatnonzero(self.body)
        self.used_bins = np.unique(self.az_bin[~self.body])
        self.solid_shade = np.where(self.body, AMBIENT, WALL_SHADE).astype(np.float32)
        coarse_floor, coarse_xy = _floor_points(camera, camera.pixel_grid(COARSE))
        self.coarse_idx = np.flatnonzero(coarse_floor & ~camera.hides(coarse_xy))
        self.coarse_xy = coarse_xy[self.coarse_idx].astype(np.float32)
        view = np.column_stack([cam[:2] - self.coarse_xy, np.full(len(self.coarse_xy), cam[2])])
        self.coarse_view = (view / np.linalg.norm(view, axis=1, keepdims=True)).T.astype(np.float32)
        self.coarse_shape = (h // COARSE, w // COARSE)
        n = h * w * 3
        bank_rng = np.random.default_rng(noise_seed)
        self.noise = (NOISE_SIGMA * bank_rng.standard_normal(2 * n)).astype(np.float32)
        self.colours = {k: _packed(v) for k, v in (("wall", WALL_COLOUR), ("skirting",
                        SKIRTING_COLOUR), ("ceiling", CEILING_COLOUR), ("robot", ROBOT_COLOUR))}

    # --- per frame -----------------------------------------------------------------------
    def _wall_depth(self, world: World, cam_xy: np.ndarray, yaw: float) -> np.ndarray:
        """Horizontal distance to the first wall per azimuth bin (inf where none), float32;
        only the bins some pixel outside the robot's body looks along are cast."""
        none = np.full(AZIMUTH_BINS, np.inf, np.float32)
        if len(world.walls) == 0:
            return none
        p0, p1 = world.walls[:, 0], world.walls[:, 1]
        e = p1 - p0
        rel = p0 - cam_xy
        along = np.clip(-np.einsum("ij,ij->i", rel, e) / np.maximum(np.einsum("ij,ij->i", e, e),
                                                                     1e-12), 0.0, 1.0)
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        ahead = (rel @ heading > 0) | ((rel + e) @ heading > 0)  # the cast bins all look ahead
        near = ahead & (np.hypot(*(rel + along[:, None] * e).T) < WALL_REACH)
        e, rel = e[near], rel[near]
        if len(e) == 0:
            return none
        ang = self.bin_az[self.used_bins] + yaw
        dx, dy = np.cos(ang)[:, None], np.sin(ang)[:, None]
        denom = dx * e[:, 1] - dy * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rel[:, 0] * e[:, 1] - rel[:, 1] * e[:, 0]) / denom
            s = (rel[:, 0] * dy - rel[:, 1] * dx) / denom
        hit = (np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        none[self.used_bins] = np.where(hit, t, np.inf).min(axis=1)
        return none

    def _shading(self, world: World, pose: np.ndarray, light: float):
        """Diffuse shading m_d and specular term m_s of the floor, full size (float32).

        Worked in the robot frame, where each coarse floor point's view vector is fixed."""
        m_d = np.full(len(self.coarse_xy), AMBIENT, np.float32)
        m_s = np.zeros(len(self.coarse_xy), np.float32)
        px, py = self.coarse_xy[:, 0], self.coarse_xy[:, 1]
        vx, vy, vz = self.coarse_view
        cam_xy = self.camera.position[:2]
        if len(world.lamps):
            lamps = observe_many(np.broadcast_to(pose, (len(world.lamps), 3)), world.lamps)
            lamps = lamps[np.hypot(*(lamps - cam_xy).T) < LAMP_REACH].astype(np.float32)
        if len(world.lamps) and len(lamps):
            H = np.float32(world.lamp_height)
            lx = lamps[:, 0:1] - px
            ly = lamps[:, 1:2] - py
            d2 = lx * lx + ly * ly + H * H
            inv_d = 1.0 / np.sqrt(d2)
            m_d += (LAMP_DIFFUSE * H**3) * (inv_d * inv_d * inv_d).sum(axis=0)
            ahead = lamps[:, 0] > cam_xy[0]  # a lamp behind mirrors onto the hidden floor
            if light > 0 and ahead.any():
                lx, ly, inv_d = lx[ahead], ly[ahead], inv_d[ahead]
                hx, hy, hz = lx * inv_d + vx, ly * inv_d + vy, H * inv_d + vz
                cos_h = hz / np.sqrt(hx * hx + hy * hy + hz * hz)
                lobe = np.exp(SHININESS * np.log(np.maximum(cos_h, 1e-6))) * (inv_d * inv_d)
                m_s += (light * LAMP_SPECULAR * H * H) * lobe.sum(axis=0)
        if len(world.sun):
            sun = observe_many(np.broadcast_to(pose, (len(world.sun), 3)), world.sun[:, :2])
            dist = np.hypot(px[:, None] - sun[:, 0], py[:, None] - sun[:, 1])
            patch = np.clip((world.sun[:, 2] - dist) / 0.3 + 0.5, 0.0, 1.0).max(axis=1)
            m_d += (SUN_DIFFUSE * patch).astype(np.float32)
            m_s += (light * SUN_SPECULAR * patch).astype(np.float32)
        size = (self.camera.width, self.camera.height)

        def up(values: np.ndarray) -> np.ndarray:
            grid = np.zeros(self.coarse_shape[0] * self.coarse_shape[1], np.float32)
            grid[self.coarse_idx] = values
            grid = grid.reshape(self.coarse_shape)
            return cv2.resize(grid, size, interpolation=cv2.INTER_LINEAR).reshape(-1)

        return up(m_d), up(m_s)

    def _circles(self, world: World, pose: np.ndarray, albedo: np.ndarray,
                 visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blend the circles into the albedo planes (3, H*W) in 0..255, in place, anti-aliased
        by their pixel coverage; return the ids and centre pixels of those in view."""
        cam = self.camera
        h, w = self.shape
        r = world.circle_radius
        local = observe_many(np.broadcast_to(pose, (len(world.landmarks), 3)), world.landmarks)
        ahead = local - [cam.mount_forward, 0.0]
        near = np.flatnonzero((np.hypot(*ahead.T) < cam.max_range + r) & (ahead[:, 0] > r))
        if len(near) == 0:
            return np.zeros(0, int), np.zeros((0, 2))
        ring = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        pts = local[near, None, :] + r * np.stack([np.cos(ring), np.sin(ring)], -1)
        hom = np.concatenate([pts, np.ones(pts.shape[:2] + (1,))], -1) @ cam.homography.T
        front = np.all(hom[..., 2] > 1e-9, axis=1)
        uv = hom[..., :2] / np.where(front[:, None, None], hom[..., 2:], 1.0)
        lo = np.floor(uv.min(axis=1)).astype(int)
        hi = np.ceil(uv.max(axis=1)).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w - 1, h - 1])
        keep = front & np.all(hi >= lo, axis=1)
        near, lo, hi = near[keep], lo[keep], hi[keep]
        if len(near):
            size = hi - lo + 1
            count = size[:, 0] * size[:, 1]
            owner = np.repeat(np.arange(len(near)), count)
            k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
            u = lo[owner, 0] + k % size[owner, 0]
            v = lo[owner, 1] + k // size[owner, 0]
            cover = _coverage(cam, np.column_stack([u, v]).astype(float), local[near[owner]], r)
            pix = v * w + u
            cover *= visible[pix]
            shade = np.where(world.polarity[near[owner]], CIRCLE_ALBEDO[True],
                             CIRCLE_ALBEDO[False])
            hit, where = np.unique(pix, return_inverse=True)
            total = np.bincount(where, cover, len(hit))
            tint = np.bincount(where, cover * shade, len(hit))
            keep_floor = (1.0 - total).astype(np.float32)
            albedo[:, hit] = albedo[:, hit] * keep_floor + (255.0 * tint).astype(np.float32)
        centre_uv, inside_img = cam.project(local[near])
        cu = np.clip(np.round(centre_uv[:, 0]).astype(int), 0, w - 1)
        cv_ = np.clip(np.round(centre_uv[:, 1]).astype(int), 0, h - 1)
        seen = inside_img & visible[cv_ * w + cu]
        return world.ids[near[seen]].astype(int), centre_uv[seen]

    def _to_uint8(self, planes: np.ndarray) -> np.ndarray:
        """(3, H*W) float32 in [0, 1] -> (H, W, 3) uint8, rounded and saturated."""
        h, w = self.shape
        u8 = cv2.convertScaleAbs(np.maximum(planes, np.float32(0.0)), alpha=255.0)
        return cv2.merge([p.reshape(h, w) for p in u8])

    def render(self, world: World, pose, light: float, rng: np.random.Generator,
               exposure: float = 1.0, psf: float = 0.0) -> Frame:
        """The frame seen from robot pose (x, y, theta) in `world`, through a lens whose
        point-spread function is a Gaussian of sd `psf` px (0: none)."""
        pose = np.asarray(pose, float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"render: pose must be 3 finite numbers, got {pose!r}")
        if not (light >= 0 and np.isfinite(light)) or not (exposure > 0 and np.isfinite(exposure)):
            raise ValueError(f"render: need light >= 0 and exposure > 0, got {light}, {exposure}")
        if not (psf >= 0 and np.isfinite(psf)):
            raise ValueError(f"render: need psf >= 0 px, got {psf}")
        h, w = self.shape
        cam = self.camera
        c, s = np.cos(pose[2]), np.sin(pose[2])
        cam_xy = pose[:2] + cam.mount_forward * np.array([c, s])
        c32, s32 = np.float32(c), np.float32(s)
        wx = np.float32(pose[0]) + c32 * self.floor_x - s32 * self.floor_y
        wy = np.float32(pose[1]) + s32 * self.floor_x + c32 * self.floor_y
        # texel indices; the offset keeps them positive (truncation is then floor) for worlds
        # within 20 km of the origin, at float32 steps of 1/8 texel
        tx = (wx * np.float32(1.0 / TEXEL) + np.float32(2**20)).astype(np.int32) & (TILE - 1)
        ty = (wy * np.float32(1.0 / TEXEL) + np.float32(2**20)).astype(np.int32) & (TILE - 1)
        texel = np.take(_packed_texture(world.texture_seed), ty * TILE + tx)

        depth = np.take(self._wall_depth(world, cam_xy, float(pose[2])), self.az_bin)
        wall = ~(self.rho < depth)  # rays above the horizon (rho = inf) always see a wall
        floor = ~wall & ~self.body
        z = cam.mount_height + np.minimum(depth, np.float32(1e6)) * self.slope
        col = self.colours
        solid = np.where(z < SKIRTING_HEIGHT, col["skirting"],
                         np.where(z > world.lamp_height, col["ceiling"], col["wall"]))
        packed = np.where(floor, texel, solid)
        packed[self.body_idx] = col["robot"]
        planes = cv2.split(packed.view(np.uint8).reshape(h, w, 4))[:3]
        albedo = np.stack(planes).reshape(3, -1).astype(np.float32)  # (3, H*W), 0..255
        ids, pxs = self._circles(world, pose, albedo, floor)

        m_d, m_s = self._shading(world, pose, float(light))
        m_d = np.where(floor, m_d, self.solid_shade)
        m_s = np.where(floor, m_s * np.float32(exposure), np.float32(0.0))
        n = h * w * 3
        off = int(rng.integers(0, n))
        diffuse = albedo * (m_d * np.float32(exposure / 255.0))
        if psf > 0:
            def blur(plane: np.ndarray) -> np.ndarray:
                return cv2.GaussianBlur(plane.reshape(h, w), (0, 0), psf).reshape(-1)

            diffuse, m_s = np.stack([blur(p) for p in diffuse]), blur(m_s)
        diffuse += self.noise[off : off + n].reshape(3, -1)
        image = diffuse + m_s
        return Frame(
            image=self._to_uint8(image),
            diffuse=self._to_uint8(diffuse),
            highlight_mask=(m_s > HIGHLIGHT_LEVEL).reshape(h, w),
            floor=floor.reshape(h, w),
            landmark_ids=ids,
            landmark_px=pxs,
        )


@lru_cache(maxsize=4)
def renderer(camera: Camera = DEFAULT_CAMERA) -> Renderer:
    """The shared renderer of a camera (its precomputation is done once)."""
    return Renderer(camera)


def render(world: World, pose, light: float, rng: np.random.Generator, exposure: float = 1.0,
           camera: Camera = DEFAULT_CAMERA, psf: float = 0.0) -> Frame:
    """The frame the camera sees from robot pose (x, y, theta) in `world` (see `Renderer`)."""
    return renderer(camera).render(world, pose, light, rng, exposure, psf)


def demo_world(seed: int = 0, length: float = 30.0, width: float = 2.4) -> World:
    """A straight corridor along +x from x = 0 with circles every 0.7 m or so, a lamp every
    4 m on its centre line and a sunlit patch by a door in its right wall at x = 18 m."""
    rng = np.random.default_rng(seed)
    xs = np.arange(0.8, length - 0.5, 0.7)
    xs = xs + rng.uniform(-0.15, 0.15, len(xs))
    ys = rng.uniform(-width / 2 + 0.35, width / 2 - 0.35, len(xs))
    hw = width / 2
    lamp_x = np.arange(2.0, length, 4.0)
    walls = [((0.0, -hw), (17.2, -hw)), ((18.8, -hw), (length, -hw)), ((0.0, hw), (length, hw)),
             ((0.0, -hw), (0.0, hw)), ((length, -hw), (length, hw)),
             ((17.2, -hw), (17.2, -hw - 1.0)), ((18.8, -hw), (18.8, -hw - 1.0)),
             ((17.2, -hw - 1.0), (18.8, -hw - 1.0))]
    return World(
        landmarks=np.column_stack([xs, ys]),
        polarity=rng.random(len(xs)) < 0.5,
        walls=np.array(walls, float),
        lamps=np.column_stack([lamp_x, np.zeros(len(lamp_x))]),
        sun=np.array([[18.0, -hw + 0.2, 1.0]]),
        ids=np.arange(1, len(xs) + 1),
        texture_seed=seed,
    )
