"""Floor-plane calibration: pixels to floor cm through the camera's lens and its view of the floor.

The paper maps pixels to the floor with one scale (the robot's 16 cm plate as the ruler, equation 2).
That is exact only for a perfect camera looking straight down. A real IP camera hangs a few degrees
off vertical and its wide-angle lens bends straight lines (barrel distortion), so one px/cm scale
puts cells and corrections several cm off near the frame's edges. This module calibrates both:

- **Intrinsics and lens distortion** from a printed chessboard seen in several poses
  (:func:`find_board`: ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``;
  :func:`calibrate_intrinsics`: ``cv2.calibrateCamera``, OpenCV's 5-coefficient model
  ``(k1, k2, p1, p2, k3)``).
- **The camera-to-floor homography** from the board lying flat on the floor at a known place (or from
  four or more marks on the floor whose positions are known): the detected points are undistorted
  and :func:`floor_homography` fits the plane-to-plane map (``cv2.findHomography``).

Two floor models share one interface (:class:`FloorModel`):

- :class:`ScaleFloor`: a single px/cm scale, an explicit mode (``floor = None`` in
  :func:`hsp_lib.vision.perception.perceive` means this mode with the scale from the robot's box).
  Floor cm are measured from the image's top-left corner.
- :class:`FloorCalibration`: undistort, then the homography. Floor cm are those of the points the
  homography was fitted to (the board's placement, or the floor marks).

Only the few points a perception cycle needs are undistorted (the robot and target centres, two
points along the heading, the plot centres), never the whole image: the cycle stays fast.

Conventions as everywhere in :mod:`hsp_lib.vision`: pixels (x, y) = (column, row) with pixel i's
centre at coordinate i; floor cm x right, y down (the image axes); headings in degrees clockwise
from +x.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from ..kit.jsonio import read_json, write_json
from .rig import RIG


# ----------------------------------------------------------------------------- the lens (OpenCV's model)
def distort_normalised(xy, dist) -> np.ndarray:
    """Ideal normalised image coordinates (x/z, y/z) to distorted ones, OpenCV's model
    ``dist = (k1, k2, p1, p2[, k3])``."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    k1, k2, p1, p2, k3 = (list(dist) + [0.0] * 5)[:5]
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([xd, yd])


def undistort_normalised(xy_d, dist, iters: int = 30, tol: float = 1e-13) -> np.ndarray:
    """Inverse of :func:`distort_normalised` by Newton's method on the 2x2 Jacobian, until no
    coordinate moves by ``tol`` (a handful of steps for barrel distortion as strong as k1 = -0.3 in
    the frame's corners)."""
    xy_d = np.asarray(xy_d, float).reshape(-1, 2)
    k1, k2, p1, p2, k3 = (list(dist) + [0.0] * 5)[:5]
    if not any((k1, k2, p1, p2, k3)):
        return xy_d.copy()
    xy = xy_d.copy()
    for _ in range(iters):
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        drad = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        fx = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xy_d[:, 0]
        fy = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - xy_d[:, 1]
        a = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
        b = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
        d = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
        det = a * d - b * b
        sx, sy = (d * fx - b * fy) / det, (a * fy - b * fx) / det
        xy = np.column_stack([x - sx, y - sy])
        if max(float(np.max(np.abs(sx), initial=0.0)), float(np.max(np.abs(sy), initial=0.0))) < tol:
            break
    return xy


def _apply_h(h: np.ndarray, pts) -> np.ndarray:
    p = np.asarray(pts, float).reshape(-1, 2)
    q = p @ h[:, :2].T + h[:, 2]
    return q[:, :2] / q[:, 2:3]


# ----------------------------------------------------------------------------- the board
@dataclass(frozen=True)
class Board:
    """A printed chessboard: ``cols`` x ``rows`` inner corners, squares of ``square_cm``."""

    cols: int = 9
    """Inner corners along the board's x (one odd, one even count: the pattern has one orientation)."""
    rows: int = 6
    """Inner corners along the board's y."""
    square_cm: float = 4.0
    """Side of one printed square, cm (9 x 6 inner corners of 4 cm: a 40 x 28 cm board, A2 paper)."""

    def __post_init__(self):
        if self.cols < 3 or self.rows < 3 or (self.cols - self.rows) % 2 == 0:
            raise ValueError(f"board needs >= 3 inner corners a side, one count odd and one even; got {self.cols}x{self.rows}")
        if not (math.isfinite(self.square_cm) and self.square_cm > 0):
            raise ValueError(f"board square_cm must be positive, got {self.square_cm!r}")

    @property
    def size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize``."""
        return self.cols, self.rows

    def corners(self) -> np.ndarray:
        """Inner corners in board cm, (cols * rows, 2), row by row from the first corner: OpenCV's order."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.column_stack([i.ravel(), j.ravel()]).astype(float) * self.square_cm

    @property
    def centre_cm(self) -> tuple[float, float]:
        """The board's centre in its own cm (the middle of the inner corners)."""
        return (self.cols - 1) * self.square_cm / 2, (self.rows - 1) * self.square_cm / 2

    def on_floor(self, x_cm: float, y_cm: float, angle_deg: float = 0.0) -> np.ndarray:
        """Floor cm of the inner corners of the board lying flat with its centre at (x, y), turned by
        ``angle_deg`` (clockwise, the heading convention) from the floor's x axis."""
        b = self.corners() - np.array(self.centre_cm)
        t = math.radians(angle_deg)
        rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        return b @ rot.T + (x_cm, y_cm)


BOARD = Board()
"""The kit's board: 9 x 6 inner corners of 4 cm."""


def find_board(image: np.ndarray, board: Board = BOARD, subpix: bool = True) -> np.ndarray | None:
    """The board's inner corners in ``image`` px, (N, 2) in :meth:`Board.corners` order, or None when
    the whole board is not found (``cv2.findChessboardCorners``, refined by ``cv2.cornerSubPix``)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(grey, board.size, flags=flags)
    if not ok or corners is None:
        return None
    if subpix:
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), crit)
    return np.asarray(corners, float).reshape(-1, 2)


def order_like(corners_px: np.ndarray, expected_px: np.ndarray) -> np.ndarray:
    """``corners_px`` or its reverse, whichever lies nearer ``expected_px`` (the board's corners as a
    rough model predicts them): OpenCV may start the grid at either end of the board."""
    c, e = np.asarray(corners_px, float), np.asarray(expected_px, float)
    return c if np.sum((c - e) ** 2) <= np.sum((c[::-1] - e) ** 2) else c[::-1].copy()


CALIB_FLAGS = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_ASPECT_RATIO
"""The default lens model: square pixels (fx = fy), k1, k2 (radial) free; k3 and the tangential p1, p2
fixed at zero (enough for a typical IP camera and far better conditioned from a dozen views; pass
``flags=0`` for all five coefficients and two focal lengths)."""


def calibrate_intrinsics(views: list[np.ndarray | None], board: Board, image_wh=RIG.image_wh,
                         flags: int = CALIB_FLAGS) -> tuple[np.ndarray, np.ndarray, float]:
    """``cv2.calibrateCamera`` on the board corners of several views (each (N, 2) px from
    :func:`find_board`). Returns (camera matrix 3x3, distortion (k1, k2, p1, p2, k3), RMS
    reprojection error px). The views must not all be of one plane seen from one place: include
    the board tilted (propped up or held) in a few of them, or the focal length is not determined."""
    found = [v for v in views if v is not None]
    if len(found) < 3:
        raise ValueError(f"intrinsic calibration needs the board found in at least 3 views, got {len(found)}")
    obj = np.column_stack([board.corners(), np.zeros(board.cols * board.rows)]).astype(np.float32)
    rms, k, d, _, _ = cv2.calibrateCamera([obj] * len(found), [v.astype(np.float32).reshape(-1, 1, 2) for v in found],
                                          tuple(int(s) for s in image_wh), None, None, flags=flags)
    dist = (list(np.asarray(d, float).ravel()) + [0.0] * 5)[:5]
    return np.asarray(k, float), np.asarray(dist, float), float(rms)


def floor_homography(points_px, floor_cm, camera_matrix, dist) -> np.ndarray:
    """The homography from undistorted pixels to floor cm, fitted to four or more image points whose
    floor positions are known (the corners of a board lying flat at a known place, or floor marks)."""
    px, fl = np.asarray(points_px, float).reshape(-1, 2), np.asarray(floor_cm, float).reshape(-1, 2)
    if len(px) < 4 or len(px) != len(fl):
        raise ValueError(f"the floor homography needs >= 4 matching image/floor points, got {len(px)} and {len(fl)}")
    k = np.asarray(camera_matrix, float)
    und = _apply_h(k, undistort_normalised(_apply_h(np.linalg.inv(k), px), dist))
    h, _ = cv2.findHomography(und, fl, 0)
    if h is None:
        raise ValueError("the floor points are degenerate (collinear?); no homography")
    return np.asarray(h, float) / h[2, 2]


# ----------------------------------------------------------------------------- the floor models
@runtime_checkable
class FloorModel(Protocol):
    """Pixels <-> floor cm and image heading -> floor heading."""

    @property
    def name(self) -> str:
        """Which floor model this is ("scale" or "calibrated")."""

    def to_floor(self, px) -> np.ndarray:
        """(N, 2) px -> (N, 2) floor cm."""

    def to_pixel(self, cm) -> np.ndarray:
        """(N, 2) floor cm -> (N, 2) px."""

    def floor_heading(self, center_px, heading_deg: float) -> float:
        """The floor heading (degrees) of a heading measured in the image at ``center_px``."""


def _heading_via(model: FloorModel, center_px, heading_deg: float, length_px: float) -> float:
    t = math.radians(heading_deg)
    c = np.asarray(center_px, float).reshape(2)
    a, b = model.to_floor(np.array([c, c + length_px * np.array([math.cos(t), math.sin(t)])]))
    return float(math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) % 360.0)


@dataclass(frozen=True)
class ScaleFloor:
    """The scale mode: one isotropic px/cm scale, floor cm from the image's top-left corner, floor
    headings equal to image headings. Exact only for a perfect camera straight above the floor."""

    px_per_cm: float
    """Image scale (the paper's ruler: the robot's box side / 16 cm, equation 2)."""
    name: str = "scale"
    """Which floor model this is (logs and tables)."""

    def __post_init__(self):
        if not (isinstance(self.px_per_cm, (int, float)) and math.isfinite(self.px_per_cm) and self.px_per_cm > 0):
            raise ValueError(f"px_per_cm must be a positive number, got {self.px_per_cm!r}")

    def to_floor(self, px) -> np.ndarray:
        return np.asarray(px, float).reshape(-1, 2) / self.px_per_cm

    def to_pixel(self, cm) -> np.ndarray:
        return np.asarray(cm, float).reshape(-1, 2) * self.px_per_cm

    def floor_heading(self, center_px, heading_deg: float) -> float:
        return float(heading_deg)


def _matrix(v, shape, what) -> np.ndarray:
    a = np.asarray(v, float)
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {a.shape}")
    return a


@dataclass(frozen=True)
class FloorCalibration:
    """A calibrated camera's floor: undistort with the intrinsics, then the floor homography."""

    camera_matrix: tuple | list | np.ndarray
    """3x3 intrinsics (fx, 0, cx; 0, fy, cy; 0, 0, 1), px, row by row."""
    dist_coeffs: tuple | list | np.ndarray
    """Lens distortion (k1, k2, p1, p2, k3), OpenCV's model on normalised coordinates."""
    homography: tuple | list | np.ndarray
    """3x3 map from undistorted px (homogeneous) to floor cm, row by row."""
    image_wh: tuple = RIG.image_wh
    """Frame size the calibration holds for, px."""
    rms_px: float = 0.0
    """``cv2.calibrateCamera``'s RMS reprojection error over the board views, px."""
    floor_rms_px: float = 0.0
    """RMS distance between the floor board's detected corners and where this calibration puts them, px."""
    n_views: int = 0
    """Board views the intrinsics were fitted to."""
    source: str = ""
    """Where the calibration came from."""
    name: str = field(default="calibrated", repr=False)
    """Which floor model this is (logs and tables)."""

    def __post_init__(self):
        k = _matrix(self.camera_matrix, (3, 3), "camera_matrix")
        h = _matrix(self.homography, (3, 3), "homography")
        d = np.asarray(self.dist_coeffs, float).ravel()
        if not (np.all(np.isfinite(k)) and np.all(np.isfinite(h)) and np.all(np.isfinite(d))):
            raise ValueError("floor calibration has non-finite numbers")
        for f, v in (("camera_matrix", k), ("homography", h)):
            object.__setattr__(self, f, tuple(tuple(float(x) for x in row) for row in v))
        object.__setattr__(self, "dist_coeffs", tuple(float(x) for x in (list(d) + [0.0] * 5)[:5]))
        object.__setattr__(self, "image_wh", tuple(int(v) for v in self.image_wh))

    @cached_property
    def _k(self) -> np.ndarray:
        return np.asarray(self.camera_matrix, float)

    @cached_property
    def _g(self) -> np.ndarray:          # normalised camera coordinates -> floor cm
        return np.asarray(self.homography, float) @ self._k

    @cached_property
    def _g_inv(self) -> np.ndarray:
        return np.linalg.inv(self._g)

    def to_floor(self, px) -> np.ndarray:
        n = undistort_normalised(_apply_h(np.linalg.inv(self._k), px), self.dist_coeffs)
        return _apply_h(self._g, n)

    def to_pixel(self, cm) -> np.ndarray:
        return _apply_h(self._k, distort_normalised(_apply_h(self._g_inv, cm), self.dist_coeffs))

    def floor_heading(self, center_px, heading_deg: float, length_px: float = 8.0) -> float:
        """The centre and a point ``length_px`` along the image heading, both taken to the floor,
        give the floor heading (the local map of a direction; exact as ``length_px`` -> 0)."""
        return _heading_via(self, center_px, heading_deg, length_px)

    def camera_pose(self) -> dict:
        """The camera's pose over the floor recovered from the homography and the intrinsics:
        height above the floor (cm), tilt off vertical (degrees), the floor point straight below it."""
        m = np.linalg.inv(self._g)                    # floor cm -> normalised = lambda [r1 r2 t]
        lam = 1.0 / np.linalg.norm(m[:, 0])
        r1, r2, t = m[:, 0] * lam, m[:, 1] * lam, m[:, 2] * lam
        if t[2] < 0:                                   # the floor lies in front of the camera
            r1, r2, t = -r1, -r2, -t
        r = np.column_stack([r1, r2, np.cross(r1, r2)])
        u, _, vt = np.linalg.svd(r)
        r = u @ vt                                     # nearest rotation
        c = -r.T @ t
        return {"height_cm": float(abs(c[2])), "tilt_deg": float(math.degrees(math.acos(min(1.0, abs(r[2, 2]))))),
                "below_cm": (float(c[0]), float(c[1]))}

    @property
    def focal_px(self) -> tuple[float, float]:
        return self.camera_matrix[0][0], self.camera_matrix[1][1]

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("name")
        d["camera_matrix"] = [list(r) for r in self.camera_matrix]
        d["homography"] = [list(r) for r in self.homography]
        d["dist_coeffs"], d["image_wh"] = list(self.dist_coeffs), list(self.image_wh)
        return d

    @classmethod
    def from_dict(cls, d, path="floor calibration", prefix: str = "") -> FloorCalibration:
        """From :meth:`as_dict`'s form, checked (:func:`check_floor_dict`)."""
        check_floor_dict(d, path, prefix)
        return cls(d["camera_matrix"], d["dist_coeffs"], d["homography"], tuple(d["image_wh"]),
                   float(d.get("rms_px", 0.0)), float(d.get("floor_rms_px", 0.0)), int(d.get("n_views", 0)),
                   str(d.get("source", "")))

    def save(self, path) -> Path:
        return write_json(path, self.as_dict())

    @classmethod
    def load(cls, path) -> FloorCalibration:
        return cls.from_dict(read_json(path, "no floor calibration file"), Path(path))


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_floor_dict(d, path, prefix: str = "") -> None:
    """A floor calibration :meth:`FloorCalibration.from_dict` can use, or one ValueError naming the
    file and the field (``prefix`` names the section it sits in, e.g. ``"floor."``)."""
    if not isinstance(d, dict):
        raise ValueError(f"{path}: field {prefix.rstrip('.') or 'floor calibration'!r} must be a JSON object, "
                         f"got {type(d).__name__}")
    for k in ("camera_matrix", "dist_coeffs", "homography", "image_wh"):
        if k not in d:
            raise ValueError(f"{path}: field '{prefix}{k}' is missing")

    def mat(k):
        v = d[k]
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) and len(r) == 3 for r in v)
                and all(_is_num(x) for r in v for x in r)):
            raise ValueError(f"{path}: field '{prefix}{k}' must be a 3x3 list of finite numbers, got {v!r}")
        return np.asarray(v, float)

    k = mat("camera_matrix")
    if not (k[0, 0] > 0 and k[1, 1] > 0 and np.allclose(k[2], (0, 0, 1)) and k[1, 0] == 0):
        raise ValueError(f"{path}: field '{prefix}camera_matrix' must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                         f"with fx, fy > 0, got {d['camera_matrix']!r}")
    h = mat("homography")
    if not abs(np.linalg.det(h)) > 1e-12 * np.abs(h).max() ** 3:
        raise ValueError(f"{path}: field '{prefix}homography' is singular (no map between image and floor)")
    dc = d["dist_coeffs"]
    if not (isinstance(dc, list) and len(dc) in (4, 5) and all(_is_num(x) for x in dc)):
        raise ValueError(f"{path}: field '{prefix}dist_coeffs' must be 4 or 5 finite numbers (k1, k2, p1, p2[, k3]), got {dc!r}")
    if any(abs(x) > 10 for x in dc):
        raise ValueError(f"{path}: field '{prefix}dist_coeffs' = {dc!r} is far outside any real lens (|coefficient| > 10)")
    wh = d["image_wh"]
    if not (isinstance(wh, list) and len(wh) == 2 and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in wh)):
        raise ValueError(f"{path}: field '{prefix}image_wh' must be [width, height] in px (positive integers), got {wh!r}")
    for key in ("rms_px", "floor_rms_px"):
        if key in d and not (_is_num(d[key]) and d[key] >= 0):
            raise ValueError(f"{path}: field '{prefix}{key}' must be a non-negative number, got {d[key]!r}")
    if "n_views" in d and not (isinstance(d["n_views"], int) and not isinstance(d["n_views"], bool) and d["n_views"] >= 0):
        raise ValueError(f"{path}: field '{prefix}n_views' must be a non-negative integer, got {d['n_views']!r}")
    if not isinstance(d.get("source", ""), str):
        raise ValueError(f"{path}: field '{prefix}source' must be a string")


def floor_rms(model: FloorModel, points_px, floor_cm) -> float:
    """RMS px between image points and where ``model`` puts their known floor positions."""
    e = model.to_pixel(floor_cm) - np.asarray(points_px, float).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


def calibrate_floor(views: list[np.ndarray | None], floor_px: np.ndarray, floor_cm: np.ndarray, board: Board = BOARD,
                    image_wh=RIG.image_wh, flags: int = CALIB_FLAGS, source: str = "") -> FloorCalibration:
    """The whole calibration: intrinsics from the board ``views`` (corners px of each), the floor
    homography from ``floor_px`` (corners of the board lying flat, or floor marks) whose floor
    positions are ``floor_cm``."""
    k, d, rms = calibrate_intrinsics(views, board, image_wh, flags)
    h = floor_homography(floor_px, floor_cm, k, d)
    cal = FloorCalibration(k, d, h, tuple(image_wh), rms)
    n = sum(v is not None for v in views)
    return FloorCalibration(k, d, h, tuple(image_wh), rms, floor_rms(cal, floor_px, floor_cm), n, source)


# ----------------------------------------------------------------------------- the heading on the floor
def floor_patch(frame: np.ndarray, floor: FloorCalibration, centre_cm, size_cm: float,
                px_per_cm: float = RIG.px_per_cm, knot_px: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The floor around ``centre_cm`` as a perfect camera would see it: a square patch ``size_cm``
    wide at ``px_per_cm``, resampled from ``frame`` through the calibration (only the patch's
    pixels are mapped, never the whole frame; the map is exact every ``knot_px`` px and bilinear
    between, far below a hundredth of a px off for any real lens). Returns (patch, the floor cm of
    the patch's (0, 0))."""
    m = max(2, int(math.ceil(size_cm * px_per_cm / knot_px)))
    n = m * knot_px + 1
    origin = np.asarray(centre_cm, float) - (n - 1) / 2 / px_per_cm
    j, i = np.mgrid[0:m + 1, 0:m + 1].astype(float) * knot_px
    knots = floor.to_pixel(origin + np.column_stack([i.ravel(), j.ravel()]) / px_per_cm).reshape(m + 1, m + 1, 2)
    t = np.arange(n) / knot_px                           # bilinear between the knots, exact at them
    k0 = np.minimum(t.astype(int), m - 1)
    f = (t - k0)[:, None]
    rows = knots[k0] * (1 - f)[..., None] + knots[k0 + 1] * f[..., None]            # (n, m+1, 2)
    full = rows[:, k0] * (1 - f.T)[..., None] + rows[:, k0 + 1] * f.T[..., None]     # (n, n, 2)
    mp = full.astype(np.float32)
    patch = cv2.remap(frame, mp[..., 0], mp[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return patch, origin


def heading_on_floor(frame: np.ndarray, box, floor: FloorCalibration, method, size_diameters: float = 1.8,
                     center=None):
    """The heading measured on the floor: the detector's ``box`` is taken to the floor, the robot's
    surroundings resampled as a perfect camera would see them (:func:`floor_patch`) and ``method``
    (a :data:`hsp_lib.vision.heading.METHODS` function) run there, so its heading is the floor
    heading (a tilted camera and the lens stretch the triangle unevenly, which biases a heading
    taken in the image even when its direction is then mapped to the floor). The result's apex,
    base and corners are mapped back to ``frame`` px. ``center`` (px, the detector's plate centre;
    None: not given) is taken to the floor too and passed to ``method`` as its ``center``."""
    x0, y0, x1, y1 = (float(v) for v in box)
    mids = floor.to_floor([((x0 + x1) / 2, (y0 + y1) / 2), (x0, (y0 + y1) / 2), (x1, (y0 + y1) / 2),
                           ((x0 + x1) / 2, y0), ((x0 + x1) / 2, y1)])
    c = mids[0]
    w_cm, h_cm = float(np.hypot(*(mids[2] - mids[1]))), float(np.hypot(*(mids[4] - mids[3])))
    s = RIG.px_per_cm
    patch, origin = floor_patch(frame, floor, c, size_diameters * max(w_cm, h_cm, RIG.robot_diameter_cm / 2))
    pc = (c - origin) * s
    kw = {} if center is None else {"center": tuple((floor.to_floor([center])[0] - origin) * s)}
    res = method(patch, (pc[0] - w_cm * s / 2, pc[1] - h_cm * s / 2, pc[0] + w_cm * s / 2, pc[1] + h_cm * s / 2), **kw)

    def back(p):
        return None if p is None else tuple(float(v) for v in floor.to_pixel([origin + np.asarray(p, float) / s])[0])

    res.apex, res.base_mid = back(res.apex), back(res.base_mid)
    res.corners = [back(p) for p in res.corners]
    return res
