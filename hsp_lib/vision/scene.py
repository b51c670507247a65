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
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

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


def _floor(c: Conditions) -> np.ndarray:
    img = np.empty((IMAGE_H, IMAGE_W, 3), np.float32)
    img[:] = np.asarray(c.floor_bgr, np.float32)
    r = np.random.default_rng(c.texture_seed)
    cell = CELL_CM * PX_PER_CM * c.scale
    if c.floor_texture == "tiles":
        tile = cell * r.choice([1.0, 0.5, 2.0])
        ox, oy = r.uniform(0, tile, 2)
        xs, ys = np.arange(IMAGE_W), np.arange(IMAGE_H)
        checker = ((np.floor((xs[None, :] + ox) / tile) + np.floor((ys[:, None] + oy) / tile)) % 2)
        img *= (1.0 - 0.12 * checker)[..., None]
        lines = (((xs[None, :] + ox) % tile) < 2) | (((ys[:, None] + oy) % tile) < 2)
        img[lines] *= 0.7
    elif c.floor_texture == "noise":
        small = r.normal(0, 1, (IMAGE_H // 20 + 1, IMAGE_W // 20 + 1)).astype(np.float32)
        big = cv2.resize(small, (IMAGE_W, IMAGE_H), interpolation=cv2.INTER_CUBIC)
        fine = r.normal(0, 1, (IMAGE_H, IMAGE_W)).astype(np.float32)
        img *= (1.0 + 0.08 * big + 0.04 * fine)[..., None]
    elif c.floor_texture == "grid":
        ox, oy = r.uniform(0, cell, 2)
        xs, ys = np.arange(IMAGE_W), np.arange(IMAGE_H)
        lines = (((xs[None, :] + ox) % cell) < 1.5) | (((ys[:, None] + oy) % cell) < 1.5)
        img[lines] *= 0.85
    return img


def _draw_distractors(img: np.ndarray, c: Conditions) -> None:
    r = np.random.default_rng(c.distractor_seed)
    s = PX_PER_CM * c.scale
    for _ in range(c.n_distractors):
        kind = r.integers(5)
        col = tuple(float(v) for v in r.uniform(0, 255, 3))
        x, y = r.uniform(0, IMAGE_W), r.uniform(0, IMAGE_H)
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
           extra_robots: Sequence[Pose] = (), *, floor: Callable[[Conditions], np.ndarray] | None = None,
           overlay: Callable[[np.ndarray, Truth], None] | None = None,
           exposure: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, Truth]:
    """Render one 800x600 BGR uint8 frame and its ground truth.

    ``robot`` is a :class:`Pose` (cm, degrees) or None (no robot in view); ``target`` is (x, y) in cm
    or None. ``extra_robots`` draws further robots (only used to make bad input).

    Hooks for further condition families (:mod:`hsp_lib.vision.stress`), all None by default:
    ``floor(cond)`` returns the float32 HxWx3 floor instead of the palette floor; ``overlay(img,
    truth)`` draws on the float32 scene in place after the robot and target (occluders, parts at the
    rim, shadows, highlights), before the camera; ``exposure(img)`` maps the float32 image after the
    illumination and before blur and noise (values may exceed 255 there: bloom).
    """
    c = cond or Conditions()
    s = PX_PER_CM * c.scale
    img = _floor(c) if floor is None else floor(c)
    if c.n_distractors:
        _draw_distractors(img, c)
    r_px = ROBOT_DIAMETER_CM / 2 * s
    t_half = TARGET_SIDE_CM / 2 * s
    truth = Truth(None, None, None, None, None, s, conditions=c)
    if target is not None:
        tc = cm_to_px(target[0], target[1], c.scale)
        draw_target(img, tc, 2 * t_half, c.target_bgr)
        truth.target_center, truth.target_box = tc, _box(tc, t_half)
    for k, p in enumerate(([robot] if robot is not None else []) + list(extra_robots)):
        rc = cm_to_px(p.x, p.y, c.scale)
        draw_robot(img, rc, p.heading, r_px, c.plate_bgr, c.triangle_bgr)
        truth.robot_centers.append(rc)
        if k == 0 and robot is not None:
            truth.robot_center, truth.robot_heading, truth.robot_box = rc, float(p.heading % 360), _box(rc, r_px)
    if overlay is not None:
        overlay(img, truth)
    # Camera: illumination (gain, cast, gradient), blur, sensor noise, quantisation, JPEG.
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
    return out, truth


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
