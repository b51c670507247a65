"""The simulated top-view camera: renders the paper's rig (Section 5, Figures 16-17) with domain randomisation.

The paper's IP camera hangs 180 cm above the floor and sees 2.1 x 1.6 m in an 800x600 frame
(about 3.8 px/cm; the rig's constants are :data:`hsp_lib.vision.rig.RIG`). This module draws such frames: a floor, the robot (a 16 cm white plate with a
red isosceles triangle pointing along its heading) and the target marker (a 14 cm green square with
a white centre), then applies the camera's imperfections. Real frames from the paper's rig go
through the same detector/heading/grid code; nothing downstream knows a frame was rendered.

Coordinates and angles (the convention every perception module uses):

- Positions in cm are measured on the floor from the top-left corner of the view, x to the right,
  y downwards (the image axes). Pixel coordinates are (x, y) = (column, row), also y down.
- Heading in degrees, 0 = facing +x (image right), increasing **clockwise in the image** (because y
  points down), so 90 = facing down, 180 = left, 270 = up. Heading / 90 is minigrid's direction
  index (0 right, 1 down, 2 left, 3 up). Seen from above (camera not mirrored) clockwise is a right
  turn.

Randomisation is drawn from a seeded :class:`numpy.random.Generator`; the same seed gives the same
frame byte for byte. A *bucket* names which randomisation family is active ("clean" = none,
"all" = every family at once, any other name = that family alone at its full range); see
:data:`BUCKETS`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property, lru_cache

import cv2
import numpy as np

from .floorcal import BOARD, Board, distort_normalised, undistort_normalised
from .rig import RIG

# The rig's constants (hsp_lib.vision.rig), under the names the renderer uses.
IMAGE_W, IMAGE_H = RIG.image_w, RIG.image_h
VIEW_W_CM, VIEW_H_CM = RIG.view_w_cm, RIG.view_h_cm
PX_PER_CM = RIG.px_per_cm
ROBOT_DIAMETER_CM = RIG.robot_diameter_cm
TARGET_SIDE_CM = RIG.target_side_cm
CELL_CM = RIG.cell_cm
TRIANGLE_UV = np.array(RIG.triangle_uv)

FAMILIES = ("floor", "gain", "cast", "gradient", "noise", "blur", "jpeg", "scale", "jitter",
            "distractors", "border")
BUCKETS = ("clean",) + FAMILIES + ("all",)

FLOOR_PALETTE = np.array([  # BGR
    [150, 150, 150], [110, 150, 180], [60, 90, 130], [120, 130, 110], [160, 140, 120],
    [80, 80, 80], [190, 195, 200], [90, 120, 90], [140, 110, 150], [70, 100, 160]], dtype=np.float32)


@dataclass
class Conditions:
    """One draw of every randomisation (values of families not active are neutral)."""
    floor_bgr: tuple = (150.0, 150.0, 150.0)
    floor_texture: str = "plain"          # plain | tiles | noise | grid
    texture_seed: int = 0
    gain: float = 1.0
    cast_bgr: tuple = (1.0, 1.0, 1.0)
    gradient: tuple = (0.0, 0.0, 0.0)     # (strength, direction angle rad, unused)
    noise_sigma: float = 0.0
    blur_sigma: float = 0.0
    jpeg_quality: int = 0                 # 0 = no JPEG
    scale: float = 1.0
    plate_bgr: tuple = (235.0, 235.0, 235.0)
    triangle_bgr: tuple = (40.0, 40.0, 200.0)
    target_bgr: tuple = (60.0, 170.0, 40.0)
    n_distractors: int = 0
    distractor_seed: int = 0
    bucket: str = "clean"


def sample_conditions(rng: np.random.Generator, bucket: str = "all") -> Conditions:
    """Draw conditions for one frame; only the families ``bucket`` names are randomised."""
    if bucket not in BUCKETS:
        raise ValueError(f"unknown randomisation bucket {bucket!r}; choose one of {BUCKETS}")
    on = set(FAMILIES) if bucket == "all" else ({bucket} if bucket != "clean" else set())
    c = Conditions(bucket=bucket)
    # Always draw every value (so a seed means the same thing in every bucket), then keep those on.
    floor = FLOOR_PALETTE[rng.integers(len(FLOOR_PALETTE))] + rng.uniform(-20, 20, 3)
    texture = ("plain", "tiles", "noise", "grid")[rng.integers(4)]
    tex_seed = int(rng.integers(1 << 30))
    gain = rng.uniform(0.5, 1.5)
    cast = rng.uniform(0.8, 1.2, 3)
    grad = (rng.uniform(0.0, 0.5), rng.uniform(0, 2 * np.pi), 0.0)
    noise = rng.uniform(2.0, 8.0)
    blur = rng.uniform(0.5, 1.5)
    jpeg = int(rng.integers(40, 90))
    scale = rng.uniform(0.92, 1.08)
    plate = np.clip(np.array([235.0, 235, 235]) + rng.uniform(-30, 15, 3), 0, 255)
    tri = np.clip(np.array([40.0, 40, 200]) + rng.uniform(-30, 30, 3), 0, 255)
    tgt = np.clip(np.array([60.0, 170, 40]) + rng.uniform(-30, 30, 3), 0, 255)
    n_dis = int(rng.integers(1, 9))
    dis_seed = int(rng.integers(1 << 30))
    if "floor" in on:
        c.floor_bgr, c.floor_texture, c.texture_seed = tuple(np.clip(floor, 0, 255).tolist()), texture, tex_seed
    if "gain" in on:
        c.gain = float(gain)
    if "cast" in on:
        c.cast_bgr = tuple(cast.tolist())
    if "gradient" in on:
        c.gradient = tuple(float(g) for g in grad)
    if "noise" in on:
        c.noise_sigma = float(noise)
    if "blur" in on:
        c.blur_sigma = float(blur)
    if "jpeg" in on:
        c.jpeg_quality = jpeg
    if "scale" in on:
        c.scale = float(scale)
    if "jitter" in on:
        c.plate_bgr, c.triangle_bgr, c.target_bgr = tuple(plate.tolist()), tuple(tri.tolist()), tuple(tgt.tolist())
    if "distractors" in on:
        c.n_distractors, c.distractor_seed = n_dis, dis_seed
    return c


@dataclass
class Pose:
    """Robot pose on the floor: x, y in cm (image axes), heading in degrees (clockwise, 0 = +x)."""
    x: float
    y: float
    heading: float


@dataclass
class Truth:
    """Ground truth of a rendered frame, in pixels. Boxes are (x0, y0, x1, y1), clipped to the image."""
    robot_center: tuple | None
    robot_heading: float | None
    robot_box: tuple | None
    target_center: tuple | None
    target_box: tuple | None
    px_per_cm: float
    robot_centers: list = field(default_factory=list)   # all robots drawn (a bad-input test draws two)
    conditions: Conditions | None = None

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("conditions")
        return d


cm_to_px = RIG.cm_to_px


def _floor(c: Conditions, size=(IMAGE_W, IMAGE_H), offset: int = 0) -> np.ndarray:
    """The floor, ``size`` px; ``offset`` px of margin on every side (a canvas a tilted camera reads)."""
    W, H = size
    img = np.empty((H, W, 3), np.float32)
    img[:] = np.asarray(c.floor_bgr, np.float32)
    r = np.random.default_rng(c.texture_seed)
    cell = CELL_CM * PX_PER_CM * c.scale
    if c.floor_texture == "tiles":
        tile = cell * r.choice([1.0, 0.5, 2.0])
        ox, oy = r.uniform(0, tile, 2)
        xs, ys = np.arange(W) - offset, np.arange(H) - offset
        checker = ((np.floor((xs[None, :] + ox) / tile) + np.floor((ys[:, None] + oy) / tile)) % 2)
        img *= (1.0 - 0.12 * checker)[..., None]
        lines = (((xs[None, :] + ox) % tile) < 2) | (((ys[:, None] + oy) % tile) < 2)
        img[lines] *= 0.7
    elif c.floor_texture == "noise":
        small = r.normal(0, 1, (H // 20 + 1, W // 20 + 1)).astype(np.float32)
        big = cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC)
        fine = r.normal(0, 1, (H, W)).astype(np.float32)
        img *= (1.0 + 0.08 * big + 0.04 * fine)[..., None]
    elif c.floor_texture == "grid":
        ox, oy = r.uniform(0, cell, 2)
        xs, ys = np.arange(W) - offset, np.arange(H) - offset
        lines = (((xs[None, :] + ox) % cell) < 1.5) | (((ys[:, None] + oy) % cell) < 1.5)
        img[lines] *= 0.85
    return img


def _draw_distractors(img: np.ndarray, c: Conditions, offset: int = 0) -> None:
    r = np.random.default_rng(c.distractor_seed)
    s = PX_PER_CM * c.scale
    for _ in range(c.n_distractors):
        kind = r.integers(5)
        col = tuple(float(v) for v in r.uniform(0, 255, 3))
        x, y = r.uniform(0, IMAGE_W) + offset, r.uniform(0, IMAGE_H) + offset
        size = r.uniform(4, 14) * s
        if kind == 0:      # a plain disc (no triangle): not a robot
            cv2.circle(img, (int(x), int(y)), int(size / 2), col, -1, cv2.LINE_AA)
        elif kind == 4:    # an empty plate of the robot's size, white-ish, without its triangle
            cv2.circle(img, (int(x), int(y)), int(ROBOT_DIAMETER_CM / 2 * s * r.uniform(0.8, 1.1)),
                        tuple(float(v) for v in r.uniform(180, 250, 3)), -1, cv2.LINE_AA)
        elif kind == 1:    # a rectangle, possibly rotated
            rect = ((x, y), (size, size * r.uniform(0.3, 1.0)), r.uniform(0, 180))
            cv2.fillPoly(img, [cv2.boxPoints(rect).astype(np.int32)], col, cv2.LINE_AA)
        elif kind == 2:    # a triangle without a plate
            pts = np.array([[x, y], [x + size, y + r.uniform(-size, size)], [x + r.uniform(-size, size), y + size]])
            cv2.fillPoly(img, [pts.astype(np.int32)], col, cv2.LINE_AA)
        else:              # a cable / tape line
            x2, y2 = x + r.uniform(-150, 150), y + r.uniform(-150, 150)
            cv2.line(img, (int(x), int(y)), (int(x2), int(y2)), col, int(r.integers(2, 6)), cv2.LINE_AA)


def _fixed(p) -> tuple[int, int]:
    return int(round(p[0] * 16)), int(round(p[1] * 16))


SS = 8   # supersampling factor for the robot: exact sub-pixel geometry, area-averaged edges


def draw_robot(img: np.ndarray, center_px, heading_deg: float, radius_px: float,
               plate_bgr=(235, 235, 235), triangle_bgr=(40, 40, 200)) -> None:
    """Draw the robot (dark rim, plate, heading triangle) in place with supersampled, exact geometry."""
    cx, cy = center_px
    x0, y0 = int(np.floor(cx - radius_px)) - 2, int(np.floor(cy - radius_px)) - 2
    x1, y1 = int(np.ceil(cx + radius_px)) + 3, int(np.ceil(cy + radius_px)) + 3
    H, W = img.shape[:2]
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    w, h = x1 - x0, y1 - y0
    t = np.deg2rad(heading_deg)
    u, v = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
    tri = np.asarray(center_px) + radius_px * (TRIANGLE_UV[:, :1] * u + TRIANGLE_UV[:, 1:] * v)

    def fine(p):   # image px (pixel i spans [i - 0.5, i + 0.5), OpenCV's convention) -> fine canvas px
        return (np.asarray(p, float) - (x0, y0) + 0.5) * SS - 0.5

    def cover(fn):
        canvas = np.zeros((h * SS, w * SS), np.uint8)
        fn(canvas)
        return cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)[..., None] / 255.0

    c_f = fine(center_px)
    body = cover(lambda cv: cv2.circle(cv, (int(round(c_f[0] * 16)), int(round(c_f[1] * 16))),
                                       int(round(radius_px * SS * 16)), 255, -1, cv2.LINE_8, shift=4))
    plate = cover(lambda cv: cv2.circle(cv, (int(round(c_f[0] * 16)), int(round(c_f[1] * 16))),
                                        int(round(radius_px * 0.93 * SS * 16)), 255, -1, cv2.LINE_8, shift=4))
    tri_f = fine(tri)
    trim = cover(lambda cv: cv2.fillPoly(cv, [np.round(tri_f * 16).astype(np.int32)], 255, cv2.LINE_8, shift=4))
    patch = np.zeros((h, w, 3), np.float32)
    sub = img[cy0:cy1, cx0:cx1]
    ys, xs = slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0)
    patch[ys, xs] = sub
    rim = np.asarray(plate_bgr, np.float32) * 0.55
    patch = patch * (1 - body) + rim * body
    patch = patch * (1 - plate) + np.asarray(plate_bgr, np.float32) * plate
    patch = patch * (1 - trim) + np.asarray(triangle_bgr, np.float32) * trim
    img[cy0:cy1, cx0:cx1] = patch[ys, xs]


def draw_target(img: np.ndarray, center_px, side_px: float, target_bgr=(60, 170, 40)) -> None:
    h = side_px / 2
    x, y = center_px
    cv2.rectangle(img, _fixed((x - h, y - h)), _fixed((x + h, y + h)), tuple(map(float, target_bgr)), -1,
                  cv2.LINE_AA, shift=4)
    cv2.circle(img, _fixed((x, y)), int(round(h * 0.45 * 16)), (245.0, 245.0, 245.0), -1, cv2.LINE_AA, shift=4)


def _box(center, half) -> tuple:
    x, y = center
    return (max(0.0, x - half), max(0.0, y - half), min(float(IMAGE_W), x + half), min(float(IMAGE_H), y + half))


def render(robot: Pose | None, target: tuple | None, cond: Conditions | None = None,
           extra_robots: Sequence[Pose] = (), camera: CameraModel | None = None, *,
           floor: Callable[[Conditions], np.ndarray] | None = None,
           overlay: Callable[[np.ndarray, Truth], None] | None = None,
           exposure: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, Truth]:
    """Render one 800x600 BGR uint8 frame and its ground truth.

    ``robot`` is a :class:`Pose` (cm, degrees) or None (no robot in view); ``target`` is (x, y) in cm
    or None. ``extra_robots`` draws further robots (only used to make bad input). ``camera`` (a
    :class:`CameraModel`; None = the perfect camera straight above, the default) views the floor
    through a tilted pinhole camera with lens distortion: the floor is drawn as the perfect camera
    sees it on a canvas with a margin and resampled through ``camera`` (everything drawn lies flat on
    the floor); the truth's pixels are then the camera's projections, its heading the floor heading.

    Hooks for further condition families (:mod:`hsp_lib.vision.stress`), all None by default:
    ``floor(cond)`` returns the float32 HxWx3 floor instead of the palette floor; ``overlay(img,
    truth)`` draws on the float32 scene in place after the robot and target (occluders, parts at the
    rim, shadows, highlights), before the camera; ``exposure(img)`` maps the float32 image after the
    illumination and before blur and noise (values may exceed 255 there: bloom). With a ``camera``
    the hooks see the perfect camera's 800x600 view of the floor (the canvas without its margin; the
    hook's floor is extended into the margin by reflection), so a family can be shown through a
    tilted, distorted camera too.
    """
    c = cond or Conditions()
    if camera is not None and c.scale != 1.0:
        raise ValueError("a camera model replaces the 'scale' family (its height error is the scale change); "
                         f"got scale {c.scale!r} with a camera")
    m = 0 if camera is None else camera.margin_px()
    s = PX_PER_CM * c.scale
    if floor is None:
        img = _floor(c, (IMAGE_W + 2 * m, IMAGE_H + 2 * m), m)
    else:
        img = np.asarray(floor(c), np.float32)
        if m:
            img = cv2.copyMakeBorder(img, m, m, m, m, cv2.BORDER_REFLECT)
    if c.n_distractors:
        _draw_distractors(img, c, m)
    r_px = ROBOT_DIAMETER_CM / 2 * s
    t_half = TARGET_SIDE_CM / 2 * s
    truth = Truth(None, None, None, None, None, s, conditions=c)

    def at(x_cm, y_cm):
        u, v = cm_to_px(x_cm, y_cm, c.scale)
        return u + m, v + m

    if target is not None:
        tc = cm_to_px(target[0], target[1], c.scale)
        draw_target(img, at(*target), 2 * t_half, c.target_bgr)
        truth.target_center, truth.target_box = tc, _box(tc, t_half)
    for k, p in enumerate(([robot] if robot is not None else []) + list(extra_robots)):
        rc = cm_to_px(p.x, p.y, c.scale)
        draw_robot(img, at(p.x, p.y), p.heading, r_px, c.plate_bgr, c.triangle_bgr)
        truth.robot_centers.append(rc)
        if k == 0 and robot is not None:
            truth.robot_center, truth.robot_heading, truth.robot_box = rc, float(p.heading % 360), _box(rc, r_px)
    if overlay is not None:
        overlay(img[m:m + IMAGE_H, m:m + IMAGE_W] if m else img, truth)
    if camera is not None:
        mx, my = camera.canvas_maps(m)
        img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        _camera_truth(truth, camera, robot, target, extra_robots)
    return _sensor(img, c, exposure), truth


def _camera_truth(truth: Truth, camera: CameraModel, robot, target, extra_robots) -> None:
    """The truth's pixels as ``camera`` sees the floor: projected centres, boxes of the projected outlines."""
    ring = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    rad = ROBOT_DIAMETER_CM / 2
    truth.robot_centers = [tuple(camera.floor_to_px([(p.x, p.y)])[0]) for p in
                           ([robot] if robot is not None else []) + list(extra_robots)]
    if robot is not None:
        rim = camera.floor_to_px(np.column_stack([robot.x + rad * np.cos(ring), robot.y + rad * np.sin(ring)]))
        truth.robot_center = truth.robot_centers[0]
        truth.robot_box = _clip_box(rim)
        truth.px_per_cm = float(max(rim.max(0) - rim.min(0)) / ROBOT_DIAMETER_CM)
    if target is not None:
        h = TARGET_SIDE_CM / 2
        e = np.linspace(-h, h, 9)
        sq = np.concatenate([np.column_stack([e, np.full(9, -h)]), np.column_stack([e, np.full(9, h)]),
                             np.column_stack([np.full(9, -h), e]), np.column_stack([np.full(9, h), e])])
        truth.target_center = tuple(camera.floor_to_px([target])[0])
        truth.target_box = _clip_box(camera.floor_to_px(sq + np.asarray(target, float)))


def _clip_box(pts: np.ndarray) -> tuple:
    (x0, y0), (x1, y1) = pts.min(0), pts.max(0)
    return (max(0.0, float(x0)), max(0.0, float(y0)), min(float(IMAGE_W), float(x1)), min(float(IMAGE_H), float(y1)))


def _sensor(img: np.ndarray, c: Conditions, exposure: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """The camera's imperfections: illumination (gain, cast, gradient), ``exposure`` (a family's hook,
    e.g. bloom), blur, sensor noise, quantisation, JPEG."""
    light = np.float32(c.gain) * np.asarray(c.cast_bgr, np.float32)
    if c.gradient[0] > 0:
        xs = (np.arange(IMAGE_W, dtype=np.float32) / IMAGE_W - 0.5)
        ys = (np.arange(IMAGE_H, dtype=np.float32) / IMAGE_H - 0.5)
        g = 1.0 + c.gradient[0] * (np.cos(c.gradient[1]) * xs[None, :] + np.sin(c.gradient[1]) * ys[:, None])
        img *= g[..., None]
    img *= light
    if exposure is not None:
        img = exposure(img)
    if c.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), c.blur_sigma)
    if c.noise_sigma > 0:
        img += np.random.default_rng(c.texture_seed + 1).normal(0, c.noise_sigma, img.shape).astype(np.float32)
    out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    if c.jpeg_quality:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(c.jpeg_quality)])
        out = np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), np.uint8)
    return out


# ----------------------------------------------------------------------------- the camera model
CAMERA_HEIGHT_CM = 180.0
"""The paper's camera height; the perfect camera's focal length is ``PX_PER_CM * CAMERA_HEIGHT_CM`` px."""


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera over the floor with OpenCV's lens distortion; the default is the perfect
    camera (straight down from 180 cm over the view's centre, no distortion: exactly
    :data:`hsp_lib.vision.rig.RIG`'s px/cm map)."""

    focal_px: float = PX_PER_CM * CAMERA_HEIGHT_CM
    """Focal length, px (square pixels)."""
    principal_px: tuple = (IMAGE_W / 2, IMAGE_H / 2)
    """Principal point (cx, cy), px."""
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Lens distortion (k1, k2, p1, p2, k3) on normalised coordinates; k1 < 0 is barrel distortion."""
    height_cm: float = CAMERA_HEIGHT_CM
    """Height of the optical centre above the floor."""
    below_cm: tuple = (VIEW_W_CM / 2, VIEW_H_CM / 2)
    """The floor point straight below the optical centre, cm."""
    tilt_deg: float = 0.0
    """Angle between the optical axis and the vertical."""
    tilt_azimuth_deg: float = 0.0
    """Direction (in the image plane, degrees from +x) of the axis the camera is tilted about."""
    yaw_deg: float = 0.0
    """Rotation of the camera about the vertical (the image's axes turned from the floor's)."""

    @cached_property
    def rotation(self) -> np.ndarray:
        """World (floor x, y, z down into the floor) to camera rotation."""
        a = np.deg2rad(self.tilt_azimuth_deg)
        axis = np.array([np.cos(a), np.sin(a), 0.0]) * np.deg2rad(self.tilt_deg)
        tilt, _ = cv2.Rodrigues(axis)
        yaw, _ = cv2.Rodrigues(np.array([0.0, 0.0, np.deg2rad(self.yaw_deg)]))
        return np.asarray(tilt @ yaw, float)

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.below_cm[0], self.below_cm[1], -self.height_cm], float)

    @property
    def matrix(self) -> np.ndarray:
        """The intrinsics K."""
        return np.array([[self.focal_px, 0, self.principal_px[0]], [0, self.focal_px, self.principal_px[1]], [0, 0, 1.0]])

    def project(self, pts_xyz) -> np.ndarray:
        """World points (N, 3) cm to px."""
        pc = (np.asarray(pts_xyz, float).reshape(-1, 3) - self.centre) @ self.rotation.T
        n = distort_normalised(pc[:, :2] / pc[:, 2:3], self.dist)
        return n * self.focal_px + np.asarray(self.principal_px, float)

    def floor_to_px(self, pts_cm) -> np.ndarray:
        """Floor points (N, 2) cm to px."""
        p = np.asarray(pts_cm, float).reshape(-1, 2)
        return self.project(np.column_stack([p, np.zeros(len(p))]))

    def rays(self, px) -> np.ndarray:
        """Unit-free ray directions in world axes through pixels (N, 2)."""
        n = undistort_normalised((np.asarray(px, float).reshape(-1, 2) - self.principal_px) / self.focal_px, self.dist)
        return np.column_stack([n, np.ones(len(n))]) @ self.rotation

    def px_to_floor(self, px) -> np.ndarray:
        """Pixels (N, 2) to the floor points (N, 2) cm they see."""
        d = self.rays(px)
        lam = self.height_cm / d[:, 2]
        return self.centre[:2] + lam[:, None] * d[:, :2]

    def margin_px(self) -> int:
        """Canvas margin (px, perfect-camera scale) that holds all the floor this camera sees."""
        return _margin(self)

    def canvas_maps(self, margin: int) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` maps: each output pixel's floor point on the perfect camera's canvas."""
        return _maps(self, margin)


@lru_cache(maxsize=8)
def _margin(cam: CameraModel) -> int:
    u = np.arange(0, IMAGE_W, 8.0)
    v = np.arange(0, IMAGE_H, 8.0)
    edge = np.concatenate([np.column_stack([u, np.zeros_like(u)]), np.column_stack([u, np.full_like(u, IMAGE_H - 1)]),
                           np.column_stack([np.zeros_like(v), v]), np.column_stack([np.full_like(v, IMAGE_W - 1), v]),
                           [[IMAGE_W - 1, IMAGE_H - 1]]])
    f = cam.px_to_floor(edge)
    q = np.column_stack([cm_to_px(x, y) for x, y in f]).T
    over = max(0.0, -q[:, 0].min(), q[:, 0].max() - IMAGE_W, -q[:, 1].min(), q[:, 1].max() - IMAGE_H)
    return int(min(np.ceil(over) + 24, 600))


@lru_cache(maxsize=8)
def _maps(cam: CameraModel, margin: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:IMAGE_H, 0:IMAGE_W].astype(float)
    f = cam.px_to_floor(np.column_stack([u.ravel(), v.ravel()]))
    mx = (IMAGE_W / 2 + (f[:, 0] - VIEW_W_CM / 2) * PX_PER_CM + margin).reshape(IMAGE_H, IMAGE_W)
    my = (IMAGE_H / 2 + (f[:, 1] - VIEW_H_CM / 2) * PX_PER_CM + margin).reshape(IMAGE_H, IMAGE_W)
    return mx.astype(np.float32), my.astype(np.float32)


def sample_camera(rng: np.random.Generator, tilt_max_deg: float = 8.0, tilt_min_deg: float = 0.0, height_err: float = 0.05,
                  k1_range: tuple = (-0.30, -0.20), k2_range: tuple = (0.0, 0.08), focal_err: float = 0.03,
                  principal_err_px: float = 8.0, yaw_max_deg: float = 2.0, offset_cm: float = 5.0) -> CameraModel:
    """A real rig's camera drawn from ``rng``: tilted ``tilt_min_deg``..``tilt_max_deg`` off vertical (about a
    random horizontal axis), ``height_err`` (fraction) off 180 cm, barrel distortion with ``k1`` in
    ``k1_range`` and ``k2`` in ``k2_range`` (a typical wide-angle IP camera: about -0.25, the frame's
    corners pulled in by about 12 %), focal length within ``focal_err``, principal point within
    ``principal_err_px``, turned up to ``yaw_max_deg`` about the vertical and hung up to
    ``offset_cm`` away from above the view's centre."""
    tilt = float(rng.uniform(tilt_min_deg, tilt_max_deg))
    az = float(rng.uniform(0, 360))
    h = CAMERA_HEIGHT_CM * float(1 + rng.uniform(-height_err, height_err))
    k1, k2 = float(rng.uniform(*k1_range)), float(rng.uniform(*k2_range))
    f = PX_PER_CM * CAMERA_HEIGHT_CM * float(1 + rng.uniform(-focal_err, focal_err))
    pp = (IMAGE_W / 2 + float(rng.uniform(-principal_err_px, principal_err_px)),
          IMAGE_H / 2 + float(rng.uniform(-principal_err_px, principal_err_px)))
    yaw = float(rng.uniform(-yaw_max_deg, yaw_max_deg))
    off = rng.uniform(-offset_cm, offset_cm, 2)
    cam = CameraModel(f, pp, (k1, k2, 0.0, 0.0, 0.0), h, (VIEW_W_CM / 2, VIEW_H_CM / 2), tilt, az, yaw)
    # Hung so that the optical axis meets the floor ``off`` from the view's centre (a tilted camera's
    # foot is h tan(tilt) away from where it looks).
    seen = cam.px_to_floor([pp])[0]
    below = (VIEW_W_CM + float(off[0]) - float(seen[0]), VIEW_H_CM + float(off[1]) - float(seen[1]))
    return replace(cam, below_cm=below)


# ----------------------------------------------------------------------------- the calibration board
@dataclass(frozen=True)
class BoardPose:
    """Where the printed board is: its centre over the floor point (x, y) cm, ``height_cm`` above the
    floor, turned by ``angle_deg`` (clockwise) on the floor and lifted by ``lift_deg`` about its own
    x axis (0: lying flat on the floor)."""

    x_cm: float
    y_cm: float
    angle_deg: float = 0.0
    lift_deg: float = 0.0
    height_cm: float = 0.0


def board_corners_world(board: Board, pose: BoardPose) -> np.ndarray:
    """The board's inner corners in world cm (N, 3; z down into the floor, so above is negative)."""
    return _board_frame(board, pose, board.corners())


def _board_axes(pose: BoardPose):
    a, lift = np.deg2rad(pose.angle_deg), np.deg2rad(pose.lift_deg)
    u = np.array([np.cos(a), np.sin(a), 0.0])
    v = np.array([-np.sin(a) * np.cos(lift), np.cos(a) * np.cos(lift), -np.sin(lift)])
    o = np.array([pose.x_cm, pose.y_cm, -pose.height_cm])
    return o, u, v


def _board_frame(board: Board, pose: BoardPose, pts) -> np.ndarray:
    o, u, v = _board_axes(pose)
    b = np.asarray(pts, float).reshape(-1, 2) - np.array(board.centre_cm)
    return o + b[:, :1] * u + b[:, 1:] * v


def render_board(board: Board, pose: BoardPose, camera: CameraModel | None = None, floor_bgr=(150.0, 150.0, 150.0),
                 noise_sigma: float = 2.0, seed: int = 0, ss: int = 2) -> np.ndarray:
    """An 800x600 frame of the printed chessboard (white paper one square wide around the squares) at
    ``pose``, seen through ``camera`` (None: the perfect camera), each pixel the mean of ``ss`` x
    ``ss`` rays (exact geometry, anti-aliased edges), with a little sensor noise."""
    cam = camera or CameraModel()
    o, u, v = _board_axes(pose)
    n = np.cross(u, v)
    acc = np.zeros((IMAGE_H, IMAGE_W), np.float64)
    cx0, cy0 = board.centre_cm
    sq = board.square_cm
    lo_x, hi_x = -2 * sq - cx0, (board.cols + 1) * sq - cx0
    lo_y, hi_y = -2 * sq - cy0, (board.rows + 1) * sq - cy0
    grey = float(np.mean(floor_bgr))       # the board frames are grey: the detector of corners needs no colour
    for d32 in _subpixel_rays(cam, ss):
        d = d32.astype(float)
        lam = (o - cam.centre) @ n / (d @ n)
        p = cam.centre + lam[:, None] * d
        bx, by = (p - o) @ u, (p - o) @ v
        on = (lam > 0) & (bx >= lo_x) & (bx < hi_x) & (by >= lo_y) & (by < hi_y)
        ix, iy = np.floor((bx + cx0) / sq), np.floor((by + cy0) / sq)
        square = on & (ix >= -1) & (ix <= board.cols - 1) & (iy >= -1) & (iy <= board.rows - 1)
        black = square & ((ix + iy) % 2 == 0)
        val = np.where(on, np.where(black, 25.0, 235.0), grey)
        acc += val.reshape(IMAGE_H, IMAGE_W)
    img = acc / (ss * ss)
    if noise_sigma > 0:
        img = img + np.random.default_rng(seed).normal(0, noise_sigma, img.shape)
    return np.repeat(np.clip(img + 0.5, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


@lru_cache(maxsize=2)
def _subpixel_rays(cam: CameraModel, ss: int) -> list[np.ndarray]:
    """The ray through each of ``ss`` x ``ss`` points of every pixel (cached per camera, float32)."""
    off = (np.arange(ss) + 0.5) / ss - 0.5
    v_img, u_img = np.mgrid[0:IMAGE_H, 0:IMAGE_W].astype(float)
    return [cam.rays(np.column_stack([(u_img + dx).ravel(), (v_img + dy).ravel()])).astype(np.float32)
            for dy in off for dx in off]


def calibration_poses(board: Board = BOARD, n_flat: int = 6, n_lifted: int = 10, seed: int = 0,
                      lift_deg: tuple = (25.0, 40.0), held_cm: float = 30.0) -> list[BoardPose]:
    """Board poses for the calibration: ``n_flat`` lying flat across the floor (the frame's centre and
    towards its corners, where the distortion is strongest; laid at marked places, so their corners
    are floor marks of known position) and ``n_lifted`` held up about ``held_cm`` above the floor,
    tilted by ``lift_deg`` in varied directions (without them the focal length is not determined).
    The first pose is flat at the view's centre."""
    rng = np.random.default_rng([seed, 31])
    poses = [BoardPose(VIEW_W_CM / 2, VIEW_H_CM / 2, 0.0)]
    spots = [(0.22, 0.25), (0.78, 0.25), (0.22, 0.75), (0.78, 0.75), (0.5, 0.2), (0.5, 0.8), (0.18, 0.5), (0.82, 0.5)]
    for k in range(n_flat - 1):
        fx, fy = spots[k % len(spots)]
        poses.append(BoardPose(fx * VIEW_W_CM + rng.uniform(-4, 4), fy * VIEW_H_CM + rng.uniform(-4, 4),
                               float(rng.uniform(-20, 20))))
    half = (board.rows + 3) * board.square_cm / 2
    for k in range(n_lifted):
        lift = float(rng.uniform(*lift_deg))
        fx, fy = spots[k % len(spots)]
        x = 0.5 * VIEW_W_CM + (fx - 0.5) * 0.7 * VIEW_W_CM
        y = 0.5 * VIEW_H_CM + (fy - 0.5) * 0.7 * VIEW_H_CM
        poses.append(BoardPose(x, y, float(rng.uniform(-30, 30) + 90 * (k % 2)), lift * (1 if k % 4 < 2 else -1),
                               half * np.sin(np.deg2rad(lift)) + 2.0 + held_cm))
    return poses


def sample_scene(rng: np.random.Generator, bucket: str = "all", p_robot: float = 1.0,
                 p_target: float = 1.0, heading: float | None = None) -> tuple[Pose | None, tuple | None, Conditions]:
    """Draw a robot pose, a target position and conditions; robot and target never overlap.

    In the "border" bucket (and "all", a quarter of the time) the target may lie up to half past the
    image border and the robot's plate up to 10 % past it (its triangle stays in view).
    """
    cond = sample_conditions(rng, bucket)
    border = bucket == "border" or (bucket == "all" and rng.random() < 0.25)
    r = ROBOT_DIAMETER_CM / 2
    half_t = TARGET_SIDE_CM / 2
    w, h = VIEW_W_CM / cond.scale, VIEW_H_CM / cond.scale      # what the camera sees at this height
    x0, y0 = VIEW_W_CM / 2 - w / 2, VIEW_H_CM / 2 - h / 2
    m_r = 0.9 * r if border else r + 3
    m_t = 0.0 if border else half_t + 3
    head = float(rng.uniform(0, 360)) if heading is None else float(heading)
    want_robot, want_target = rng.random() < p_robot, rng.random() < p_target
    for _ in range(100):
        rp = (rng.uniform(x0 + m_r, x0 + w - m_r), rng.uniform(y0 + m_r, y0 + h - m_r))
        tp = (rng.uniform(x0 + m_t, x0 + w - m_t), rng.uniform(y0 + m_t, y0 + h - m_t))
        if np.hypot(rp[0] - tp[0], rp[1] - tp[1]) > r + half_t * 1.5 + 4:
            break
    robot = Pose(float(rp[0]), float(rp[1]), head) if want_robot else None
    target = (float(tp[0]), float(tp[1])) if want_target else None
    return robot, target, cond


def random_frame(seed: int, bucket: str = "all", **kw) -> tuple[np.ndarray, Truth]:
    """Render the frame a seed names: ``render(*sample_scene(default_rng(seed), bucket, ...))``."""
    robot, target, cond = sample_scene(np.random.default_rng(seed), bucket, **kw)
    return render(robot, target, cond)
