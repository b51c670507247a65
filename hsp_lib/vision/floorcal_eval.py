"""Measuring the floor-plane calibration on the simulated camera: recovery of the hidden camera, and
cells, corrections and headings with and without the calibration.

- :func:`calibrate_sim_camera` renders the printed board through a :class:`~hsp_lib.vision.scene.CameraModel`
  in :func:`~hsp_lib.vision.scene.calibration_poses` (flat at marked places, and held up tilted),
  finds the corners and calibrates (:func:`hsp_lib.vision.floorcal.calibrate_floor`); the flat
  views' corners are the floor marks of the homography.
- :func:`recovery` compares the recovered camera with the hidden one (focal length, principal point,
  k1, k2, tilt, height).
- :func:`evaluate` runs the whole perception cycle on rendered scenes seen through a camera with a
  given floor model, against the floor truth: the robot's centre relative to the target (what the
  grid and the corrections depend on), the cell, the grid direction, the floor heading and the
  linear correction. :func:`compare` does it for a perfect and a tilted, distorted camera side by
  side, with and without the calibration (bench/floor_calibration.py and notebook 06 print it).

A cell decision is only counted when the true robot centre lies at least ``margin_cm`` inside its
cell (and the true heading ``margin_deg`` inside its direction's quarter): closer to a border, the
measurement noise of any camera decides the cell (the table also gives the rate over all scenes);
and only when the robot's true plot is one of the plotted grid's (the grid holds the plots whose
centres are in view; ``off_grid_pct`` says how often it is not).
"""
from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from . import scene
from .detector import Detector
from .floorcal import BOARD, Board, FloorCalibration, FloorModel, ScaleFloor, calibrate_floor, find_board, floor_rms, order_like
from .heading import angle_error, wrap_deg
from .perception import perceive
from .rig import RIG


def calibrate_sim_camera(camera: scene.CameraModel | None, board: Board = BOARD, n_flat: int = 6,
                         n_lifted: int = 10, seed: int = 0) -> tuple[FloorCalibration, dict]:
    """Calibrate ``camera`` (None: the perfect one) from rendered board views in
    :func:`~hsp_lib.vision.scene.calibration_poses`. Returns what :func:`calibrate_views` does."""
    poses = scene.calibration_poses(board, n_flat, n_lifted, seed)
    frames = [scene.render_board(board, p, camera, seed=1000 * seed + k) for k, p in enumerate(poses)]
    return calibrate_views(frames, poses, board, source=f"rendered board views (seed {seed})")


def calibrate_views(frames: list[np.ndarray], poses: list[scene.BoardPose], board: Board = BOARD,
                    source: str = "") -> tuple[FloorCalibration, dict]:
    """Calibrate from camera ``frames`` of the board at ``poses``: all views give the intrinsics;
    those lying flat (lift and height 0; the board laid at marked places) give the floor homography
    with their corners' floor positions. Returns the calibration and {"found" (per view),
    "n_floor_points"}."""
    views = [find_board(f, board) for f in frames]
    nominal = ScaleFloor(RIG.px_per_cm)
    fpx, fcm = [], []
    for p, v in zip(poses, views):
        if v is not None and p.lift_deg == 0 and p.height_cm == 0:
            cm = board.on_floor(p.x_cm, p.y_cm, p.angle_deg)
            fpx.append(order_like(v, nominal.to_pixel(cm)))
            fcm.append(cm)
    if not fpx:
        raise ValueError("the board lying flat was found in no view; no floor homography")
    cal = calibrate_floor(views, np.concatenate(fpx), np.concatenate(fcm), board,
                          source=f"{sum(v is not None for v in views)} of {len(views)} board views found; {source}")
    return cal, {"found": [v is not None for v in views], "n_floor_points": int(sum(len(x) for x in fpx))}


def recovery(camera: scene.CameraModel, cal: FloorCalibration) -> pd.DataFrame:
    """Recovered against hidden: focal length, principal point, k1, k2, tilt, height (one row each)."""
    k = np.asarray(cal.camera_matrix)
    pose = cal.camera_pose()
    rows = [("focal length (px)", camera.focal_px, float(k[0, 0])),
            ("principal point x (px)", camera.principal_px[0], float(k[0, 2])),
            ("principal point y (px)", camera.principal_px[1], float(k[1, 2])),
            ("k1", camera.dist[0], cal.dist_coeffs[0]),
            ("k2", camera.dist[1], cal.dist_coeffs[1]),
            ("tilt off vertical (deg)", camera.tilt_deg, pose["tilt_deg"]),
            ("height above the floor (cm)", camera.height_cm, pose["height_cm"])]
    df = pd.DataFrame(rows, columns=["quantity", "hidden", "recovered"])
    df["error"] = df.recovered - df.hidden
    return df


def check_reprojection(model: FloorModel, camera: scene.CameraModel | None, board: Board = BOARD,
                       pose: scene.BoardPose | None = None) -> float:
    """RMS px between a board lying flat at a fresh place (not one calibrated on) and where ``model``
    puts its corners (nan when the board is not found)."""
    pose = pose or scene.BoardPose(0.37 * RIG.view_w_cm, 0.62 * RIG.view_h_cm, 7.0)
    v = find_board(scene.render_board(board, pose, camera, seed=99), board)
    if v is None:
        return float("nan")
    cm = board.on_floor(pose.x_cm, pose.y_cm, pose.angle_deg)
    return floor_rms(model, order_like(v, ScaleFloor(RIG.px_per_cm).to_pixel(cm)), cm)


def sample_floor_scene(rng: np.random.Generator, camera: scene.CameraModel | None) -> tuple[scene.Pose, tuple]:
    """A robot pose and a target position on the floor, both wholly in the camera's view, apart, and
    the centre of the robot's true plot (the target's + whole 30 cm steps) in view too."""
    cam = camera or scene.CameraModel()
    r, ht = RIG.robot_radius_cm, RIG.target_side_cm / 2
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    lo, hi = np.array([-0.15, -0.15]) * (RIG.view_w_cm, RIG.view_h_cm), np.array([1.15, 1.15]) * (RIG.view_w_cm, RIG.view_h_cm)

    def visible(c, rad):
        px = cam.floor_to_px(np.column_stack([c[0] + rad * np.cos(ring), c[1] + rad * np.sin(ring)]))
        return bool(np.all((px[:, 0] > 3) & (px[:, 0] < RIG.image_w - 4) & (px[:, 1] > 3) & (px[:, 1] < RIG.image_h - 4)))

    for _ in range(1000):
        rp, tp = rng.uniform(lo, hi), rng.uniform(lo, hi)
        plot = tp + RIG.cell_cm * np.round((rp - tp) / RIG.cell_cm)
        if (np.hypot(*(rp - tp)) > r + ht * 1.5 + 4 and visible(rp, r + 2) and visible(tp, ht * 1.5 + 2)
                and visible(plot, 1.0)):
            return scene.Pose(float(rp[0]), float(rp[1]), float(rng.uniform(0, 360))), (float(tp[0]), float(tp[1]))
    raise RuntimeError("no scene fits in this camera's view")


def evaluate(detector: Detector, frames: list, floors: dict[str, FloorModel | None]) -> dict[str, pd.DataFrame]:
    """One row per scene for each floor model (None: scale mode): the perception cycle against the
    floor truth. ``frames``: (frame, robot pose, target) from :func:`render_scenes`; every model
    sees every frame, one after the other (so their cycle times are measured side by side)."""
    out: dict[str, list] = {k: [] for k in floors}
    for frame, robot, target in frames:
        true_rel = np.array([robot.x - target[0], robot.y - target[1]])
        ab = np.round(true_rel / RIG.cell_cm)
        clear = float(np.min(RIG.cell_cm / 2 - np.abs(true_rel - RIG.cell_cm * ab)))
        d_true = int(round(robot.heading / 90.0)) % 4
        clear_deg = 45.0 - abs(wrap_deg(robot.heading - 90.0 * d_true))
        for name, floor in floors.items():
            t = time.perf_counter()
            p = perceive(frame, detector, "robust", floor=floor)
            ms = (time.perf_counter() - t) * 1000
            row = {"found": p.ok, "ms": ms, "clear_cm": clear, "clear_deg": clear_deg, "in_grid": False,
                   "centre_err_cm": np.nan, "heading_err_deg": np.nan, "wrong_cell": np.nan, "wrong_direction": np.nan,
                   "correction_err_cm": np.nan}
            if p.ok and p.robot_floor is not None and p.target_floor is not None:
                g, fix = p.grid, p.correction
                assert g is not None and fix is not None and p.heading is not None and p.heading.heading is not None
                rel = np.subtract(p.robot_floor, p.target_floor)
                row["centre_err_cm"] = float(np.hypot(*(rel - true_rel)))
                row["heading_err_deg"] = angle_error(p.heading.heading, robot.heading)
                row["in_grid"] = bool(0 <= g.target_cell[0] + ab[0] < g.shape[0] and 0 <= g.target_cell[1] + ab[1] < g.shape[1])
                row["wrong_cell"] = float(tuple(g.robot_offset) != (int(ab[0]), int(ab[1])))
                row["wrong_direction"] = float(fix.turn.direction != d_true)
                a, b = g.robot_offset
                want = np.array([target[0] + RIG.cell_cm * a - robot.x, target[1] + RIG.cell_cm * b - robot.y])
                row["correction_err_cm"] = float(np.hypot(fix.dx_cm - want[0], fix.dy_cm - want[1]))
            out[name].append(row)
    return {k: pd.DataFrame(v) for k, v in out.items()}


def render_scenes(camera: scene.CameraModel | None, n: int, seed: int = 0, bucket: str = "clean") -> list:
    """``n`` scenes (frame, robot pose, target) seen through ``camera``; conditions from ``bucket``
    (the scale family is left out: the camera's height error plays it)."""
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, 41])
        robot, target = sample_floor_scene(rng, camera)
        cond = scene.sample_conditions(rng, bucket)
        cond.scale = 1.0
        frame, _ = scene.render(robot, target, cond, camera=camera)
        out.append((frame, robot, target))
    return out


def summarise(df: pd.DataFrame, margin_cm: float = 1.0, margin_deg: float = 3.0) -> dict:
    """The table's numbers from :func:`evaluate`'s rows."""
    got = df[df.found.astype(bool)]
    clear = got[(got.clear_cm >= margin_cm) & got.in_grid.astype(bool)]
    clear_d = got[got.clear_deg >= margin_deg]

    def pct(s):
        return float(100 * s.mean()) if len(s) else float("nan")

    return {"scenes": len(df), "found_pct": pct(df.found.astype(float)),
            "centre_err_mean_cm": float(got.centre_err_cm.mean()), "centre_err_p99_cm": float(np.percentile(got.centre_err_cm, 99)),
            "heading_err_mean_deg": float(got.heading_err_deg.mean()),
            "heading_err_p99_deg": float(np.percentile(got.heading_err_deg, 99)),
            "wrong_cell_pct": pct(clear.wrong_cell), "wrong_cell_all_pct": pct(got.wrong_cell),
            "off_grid_pct": pct(~got.in_grid.astype(bool)),
            "wrong_direction_pct": pct(clear_d.wrong_direction), "wrong_direction_all_pct": pct(got.wrong_direction),
            "correction_err_mean_cm": float(got.correction_err_cm.mean()),
            "correction_err_p99_cm": float(np.percentile(got.correction_err_cm, 99)),
            "cycle_ms_median": float(np.median(df.ms))}


ROWS = {"perfect": "perfect camera, scale mode (the paper's)", "perfect_cal": "perfect camera, calibrated",
        "tilted": "tilt + distortion, scale mode (uncalibrated)", "calibrated": "tilt + distortion, calibrated"}
"""The table's rows."""


def compare(detector: Detector, camera_seeds=(0, 1, 2), n_per_camera: int = 100, seed: int = 7_000,
            tilt_deg: tuple = (6.0, 8.0), bucket: str = "clean", margin_cm: float = 1.0,
            margin_deg: float = 3.0) -> tuple[pd.DataFrame, list[pd.DataFrame]]:
    """The table (:data:`ROWS`): a perfect camera in scale mode (the paper's setting) and
    calibrated, a tilted, distorted camera in scale mode and calibrated, each on ``n_per_camera``
    held-out scenes (seeds from ``seed``) for each hidden camera of ``camera_seeds`` (tilt in
    ``tilt_deg``, k1 -0.2..-0.3). Returns the table and, per hidden camera, its recovery
    (:func:`recovery`)."""
    parts: dict[str, list[pd.DataFrame]] = {k: [] for k in ROWS}
    reproj: dict[str, list[float]] = {k: [] for k in ROWS}
    recov = []
    perfect_cal, _ = calibrate_sim_camera(None, seed=99)
    for cs in camera_seeds:
        cam = scene.sample_camera(np.random.default_rng([cs, 23]), tilt_max_deg=tilt_deg[1], tilt_min_deg=tilt_deg[0])
        cal, _ = calibrate_sim_camera(cam, seed=cs)
        recov.append(recovery(cam, cal))
        s = seed + 1000 * cs
        res = evaluate(detector, render_scenes(None, n_per_camera, s, bucket), {"perfect": None, "perfect_cal": perfect_cal})
        res.update(evaluate(detector, render_scenes(cam, n_per_camera, s, bucket), {"tilted": None, "calibrated": cal}))
        for k, df in res.items():
            parts[k].append(df)
        reproj["perfect"].append(check_reprojection(ScaleFloor(RIG.px_per_cm), None))
        reproj["perfect_cal"].append(check_reprojection(perfect_cal, None))
        reproj["tilted"].append(check_reprojection(ScaleFloor(RIG.px_per_cm), cam))
        reproj["calibrated"].append(check_reprojection(cal, cam))
    rows = []
    for key, name in ROWS.items():
        r = summarise(pd.concat(parts[key], ignore_index=True), margin_cm, margin_deg)
        rows.append({"camera": name, **r, "reprojection_px": float(np.nanmean(reproj[key]))})
    return pd.DataFrame(rows), recov


def goal_met(table: pd.DataFrame, limit_pct: float = 1.0) -> bool:
    """The calibration's goal: wrong cell and wrong direction at most ``limit_pct`` % after calibration."""
    row = table[table.camera == ROWS["calibrated"]].iloc[0]
    return bool(row.wrong_cell_pct <= limit_pct and row.wrong_direction_pct <= limit_pct
                and math.isfinite(row.wrong_cell_pct))
