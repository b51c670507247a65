"""Floor-plane calibration (issue 14): the camera model, the calibration, the floor models, the files."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from hsp_lib.robot.calibration import Calibration, fit_moves
from hsp_lib.vision import floorcal_eval, scene
from hsp_lib.vision.floorcal import (
    BOARD,
    FloorCalibration,
    ScaleFloor,
    calibrate_intrinsics,
    distort_normalised,
    floor_homography,
    heading_on_floor,
    undistort_normalised,
)
from hsp_lib.vision.gridplot import correction, draw_grid, locate, plot_grid
from hsp_lib.vision.heading import angle_error, robust_heading
from hsp_lib.vision.rig import RIG


def hidden_camera(seed=4):
    return scene.sample_camera(np.random.default_rng([seed, 23]), tilt_min_deg=6.0, tilt_max_deg=8.0)


def synthetic_views(cam, seed=3):
    """Exact board corners as ``cam`` projects them in the calibration poses, with 0.05 px of noise."""
    rng = np.random.default_rng(seed)
    poses = scene.calibration_poses(BOARD, seed=2)
    return poses, [cam.project(scene.board_corners_world(BOARD, p)) + rng.normal(0, 0.05, (BOARD.cols * BOARD.rows, 2))
                   for p in poses]


@pytest.fixture(scope="module")
def calibrated():
    """A hidden camera and its calibration from exact (noisy) corner positions: no rendering, fast."""
    cam = hidden_camera()
    poses, views = synthetic_views(cam)
    k, d, rms = calibrate_intrinsics(views, BOARD)
    flat = [i for i, p in enumerate(poses) if p.lift_deg == 0]
    h = floor_homography(np.concatenate([views[i] for i in flat]),
                         np.concatenate([BOARD.on_floor(poses[i].x_cm, poses[i].y_cm, poses[i].angle_deg) for i in flat]), k, d)
    return cam, FloorCalibration(k, d, h, rms_px=rms), {}


def floor_points(cam, n=400, seed=0):
    """Floor points the camera sees (inside the frame), and their px."""
    pts = np.random.default_rng(seed).uniform([-20, -20], [230, 180], (4 * n, 2))
    px = cam.floor_to_px(pts)
    ok = (px[:, 0] > 2) & (px[:, 0] < 797) & (px[:, 1] > 2) & (px[:, 1] < 597)
    return pts[ok][:n], px[ok][:n]


def test_lens_model_inverts_and_the_perfect_camera_is_the_rigs_scale():
    xy = np.random.default_rng(1).uniform(-0.8, 0.8, (200, 2))
    dist = (-0.3, 0.08, 0.001, -0.002, 0.0)
    assert undistort_normalised(distort_normalised(xy, dist), dist) == pytest.approx(xy, abs=1e-9)
    cam = scene.CameraModel()
    pts = np.array([[0.0, 0.0], [105.0, 78.75], [210.0, 157.5], [33.3, 120.0]])
    assert cam.floor_to_px(pts) == pytest.approx(np.array([RIG.cm_to_px(*p) for p in pts]), abs=1e-9)
    assert cam.px_to_floor(cam.floor_to_px(pts)) == pytest.approx(pts, abs=1e-9)
    tilted = hidden_camera()
    assert 6.0 <= tilted.tilt_deg <= 8.0 and -0.3 <= tilted.dist[0] <= -0.2
    assert tilted.px_to_floor(tilted.floor_to_px(pts)) == pytest.approx(pts, abs=1e-6)


def test_camera_off_renders_exactly_as_before_and_on_renders_through_the_camera():
    robot, target = scene.Pose(40.0, 30.0, 20.0), (160.0, 120.0)
    a, ta = scene.render(robot, target)
    b, tb = scene.render(robot, target, camera=None)
    assert np.array_equal(a, b) and ta.as_dict() == tb.as_dict()
    cam = hidden_camera()
    c, tc = scene.render(robot, target, camera=cam)
    assert c.shape == a.shape and not np.array_equal(a, c)
    assert tc.robot_center == pytest.approx(tuple(cam.floor_to_px([(robot.x, robot.y)])[0]))
    red = (c[..., 2] > 150) & (c[..., 1] < 100) & (c[..., 0] < 100)   # the triangle is where the camera puts it
    ys, xs = np.nonzero(red)
    assert np.hypot(xs.mean() - tc.robot_center[0], ys.mean() - tc.robot_center[1]) < 0.35 * tc.px_per_cm * 8
    with pytest.raises(ValueError, match="scale"):
        scene.render(robot, target, scene.Conditions(scale=1.05), camera=cam)


def test_calibration_recovers_a_known_synthetic_camera():
    """Exact board corners projected by a known camera (no rendering): intrinsics, distortion and the
    floor homography come back within tight tolerances."""
    cam = hidden_camera(7)
    poses, views = synthetic_views(cam)
    k, d, rms = calibrate_intrinsics(views, BOARD)
    assert rms < 0.1
    assert k[0, 0] == pytest.approx(cam.focal_px, rel=2e-3)
    assert k[0, 2] == pytest.approx(cam.principal_px[0], abs=1.5) and k[1, 2] == pytest.approx(cam.principal_px[1], abs=1.5)
    assert d[0] == pytest.approx(cam.dist[0], abs=0.005) and d[1] == pytest.approx(cam.dist[1], abs=0.01)
    flat = [i for i, p in enumerate(poses) if p.lift_deg == 0]
    h = floor_homography(np.concatenate([views[i] for i in flat]),
                         np.concatenate([BOARD.on_floor(poses[i].x_cm, poses[i].y_cm, poses[i].angle_deg) for i in flat]), k, d)
    cal = FloorCalibration(k, d, h, rms_px=rms)
    pts, px = floor_points(cam)
    assert np.abs(cal.to_floor(px) - pts).max() < 0.15           # cm, all over the view
    pose = cal.camera_pose()
    assert pose["tilt_deg"] == pytest.approx(cam.tilt_deg, abs=0.2)
    assert pose["height_cm"] == pytest.approx(cam.height_cm, rel=0.005)


@pytest.mark.slow
def test_calibration_from_rendered_board_views():
    """The whole path on rendered frames: the board found in every view, the camera recovered."""
    cam = hidden_camera()
    cal, info = floorcal_eval.calibrate_sim_camera(cam, n_flat=5, n_lifted=6, seed=1)
    assert all(info["found"]) and info["n_floor_points"] == 5 * BOARD.cols * BOARD.rows
    rec = floorcal_eval.recovery(cam, cal).set_index("quantity")
    assert abs(rec.loc["focal length (px)", "error"]) < 0.01 * cam.focal_px
    assert abs(rec.loc["k1", "error"]) < 0.02
    assert abs(rec.loc["tilt off vertical (deg)", "error"]) < 0.5
    assert abs(rec.loc["height above the floor (cm)", "error"]) < 3.0
    pts, px = floor_points(cam)
    err = np.hypot(*(cal.to_floor(px) - pts).T)
    assert np.median(err) < 0.1 and np.percentile(err, 99) < 1.0       # cm, to the frame's very corners
    old = np.hypot(*(ScaleFloor(RIG.px_per_cm).to_floor(px) - pts).T)
    assert np.percentile(old, 99) > 5.0                                 # the single scale is far off here
    assert floorcal_eval.check_reprojection(cal, cam) < 0.5             # px, a board at a fresh place


def test_pixel_floor_pixel_round_trip(calibrated):
    _, cal, _ = calibrated
    v, u = np.mgrid[0:600:37, 0:800:41]
    px = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    assert cal.to_pixel(cal.to_floor(px)) == pytest.approx(px, abs=1e-6)
    cm = cal.to_floor(px)
    assert cal.to_floor(cal.to_pixel(cm)) == pytest.approx(cm, abs=1e-6)


def test_calibrated_grid_names_the_true_cells_where_the_scale_does_not(calibrated):
    cam, cal, _ = calibrated
    rng = np.random.default_rng(5)
    target = (105.0, 80.0)
    tpx = tuple(cam.floor_to_px([target])[0])
    wrong = {"scale": 0, "calibrated": 0}
    n = 0
    for _ in range(300):
        r = rng.uniform([-10, -10], [220, 170])
        rel = r - target
        ab = np.round(rel / 30)
        if np.min(15 - np.abs(rel - 30 * ab)) < 1.0:                    # too near a cell border to say
            continue
        rim = cam.floor_to_px(r + 8 * np.column_stack([np.cos(np.arange(0, 6.3, 0.2)), np.sin(np.arange(0, 6.3, 0.2))]))
        if rim.min() < 0 or rim[:, 0].max() > 799 or rim[:, 1].max() > 599:
            continue
        box = (*rim.min(0), *rim.max(0))
        rpx = tuple(cam.floor_to_px([r])[0])
        grids = {name: plot_grid(box, rpx, tpx, floor=floor) for name, floor in (("scale", None), ("calibrated", cal))}
        if not all(0 <= g.target_cell[0] + ab[0] < g.shape[0] and 0 <= g.target_cell[1] + ab[1] < g.shape[1]
                   for g in grids.values()):
            continue                                                    # its true plot is not on the grid
        n += 1
        for name, g in grids.items():
            if name == "calibrated":
                assert np.all((g.centres[:, 0] > 0) & (g.centres[:, 0] < 800) & (g.centres[:, 1] > 0) & (g.centres[:, 1] < 600))
                if g.robot_offset == (int(ab[0]), int(ab[1])):
                    c = correction(g, 0.0)
                    assert (c.dx_cm, c.dy_cm) == pytest.approx(tuple(30 * ab - rel), abs=0.3)
            wrong[name] += g.robot_offset != (int(ab[0]), int(ab[1]))
    assert n > 100
    assert wrong["calibrated"] == 0 and wrong["scale"] > 0.03 * n


def test_heading_measured_on_the_floor(calibrated):
    cam, cal, _ = calibrated
    errs_img, errs_floor = [], []
    for x, y in [(5.0, 5.0), (205.0, 150.0), (200.0, 10.0), (10.0, 150.0), (105.0, 80.0)]:
        for h in (20.0, 115.0, 250.0):
            f, t = scene.render(scene.Pose(x, y, h), None, camera=cam)
            img = robust_heading(f, t.robot_box, check=None)   # in the image, without the rig-shape checks
            fl = heading_on_floor(f, t.robot_box, cal, robust_heading)                # on the floor, checked
            errs_img.append(angle_error(img.heading, h))
            errs_floor.append(angle_error(fl.heading, h))
            assert fl.apex is not None and np.hypot(*np.subtract(fl.apex, t.robot_center)) < 8 * t.px_per_cm
    assert max(errs_floor) < 1.0 and max(errs_img) > 1.5


def test_scale_mode_is_the_old_behaviour_exactly():
    """floor None (and ScaleFloor at the box's scale) give what the paper's equations 2-4 gave, to the bit."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        robot, target, cond = scene.sample_scene(rng, "scale")
        _, t = scene.render(robot, target, cond)
        d = max(t.robot_box[2] - t.robot_box[0], t.robot_box[3] - t.robot_box[1])
        step = 30 / 16 * d                                               # the old code, inline
        gx, gy = t.target_center
        xs = gx + step * np.arange(-10, 11)
        xs = xs[(xs > 0) & (xs < 800)]
        ys = gy + step * np.arange(-10, 11)
        ys = ys[(ys > 0) & (ys < 600)]
        c, r = int(np.argmin(np.abs(xs - t.robot_center[0]))), int(np.argmin(np.abs(ys - t.robot_center[1])))
        dx_old = (xs[c] - t.robot_center[0]) / (step / 30)
        dy_old = (ys[r] - t.robot_center[1]) / (step / 30)
        for floor in (None, ScaleFloor(d / 16)):
            g = plot_grid(t.robot_box, t.robot_center, t.target_center, floor=floor)
            assert not g.calibrated and np.array_equal(g.xs, xs) and np.array_equal(g.ys, ys)
            assert (g.xs[g.robot_cell[0]], g.ys[g.robot_cell[1]]) == (xs[c], ys[r])
            fix = correction(g, robot.heading)
            assert (fix.dx_cm, fix.dy_cm) == (dx_old, dy_old)
            again = locate(g, t.robot_center)
            assert again.robot_cell == g.robot_cell and correction(again, robot.heading).dx_cm == dx_old


def test_fit_moves_on_the_floor():
    """Moves measured through a tilted, distorted camera: the floor calibration gives the true counts
    per cm; the box's scale (scale mode) does not."""
    cam = hidden_camera(2)
    pts = np.array([[20.0, 20.0], [180.0, 20.0], [20.0, 140.0], [190.0, 145.0], [105.0, 80.0]])
    # the exact calibration of this camera, from its own projections of floor points
    k = cam.matrix
    grid_cm = np.random.default_rng(0).uniform([0, 0], [210, 157], (50, 2))
    cal = FloorCalibration(k, cam.dist, floor_homography(cam.floor_to_px(grid_cm), grid_cm, k, cam.dist))
    box_side = 16 * float(np.ptp(cam.floor_to_px([[105, 80], [106, 80]])[:, 0]))

    def obs(p):
        c = tuple(cam.floor_to_px([p])[0])
        return SimpleNamespace(center=c, box=(c[0] - box_side / 2, c[1] - box_side / 2, c[0] + box_side / 2,
                                              c[1] + box_side / 2), heading=0.0)

    rows, counts_per_cm = [], 69.0
    for a, b in zip(pts[:-1], pts[1:]):
        rows.append({"move": "forward", "counts": counts_per_cm * float(np.hypot(*(b - a))), "before": obs(a), "after": obs(b)})
    for c in (300, 600):
        o = obs(pts[-1])
        rows.append({"move": "turn_right", "counts": c, "before": o,
                     "after": SimpleNamespace(center=o.center, box=o.box, heading=c / 10.0)})
    on_floor, df, det = fit_moves(rows, cal)
    assert on_floor.counts_per_cm == pytest.approx(counts_per_cm, rel=1e-6) and on_floor.floor is cal
    assert det["floor_model"] == "calibrated"
    scale, _, det_s = fit_moves(rows)
    assert det_s["floor_model"] == "scale" and abs(scale.counts_per_cm / counts_per_cm - 1) > 0.01


def _write(tmp_path, d) -> str:
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(d))
    return str(p)


def test_old_calibration_file_loads_and_floor_round_trips(tmp_path, calibrated):
    _, cal, _ = calibrated
    old = Calibration.load(_write(tmp_path, {"counts_per_cm": 69.0, "counts_per_deg": 10.0, "source": "notebook 06"}))
    assert old.floor is None and old.counts_per_cm == 69.0
    assert json.loads(old.save(tmp_path / "again.json").read_text()) == {"counts_per_cm": 69.0, "counts_per_deg": 10.0,
                                                                       "source": "notebook 06"}
    new = Calibration(70.0, 9.5, "fit", cal)
    back = Calibration.load(new.save(tmp_path / "with_floor.json"))
    assert back.floor == cal
    assert back.floor.to_floor([(100.0, 200.0)]) == pytest.approx(cal.to_floor([(100.0, 200.0)]))
    assert FloorCalibration.load(cal.save(tmp_path / "floor.json")) == cal


@pytest.mark.parametrize("field, value, match", [
    ("camera_matrix", [[1, 0], [0, 1]], "floor.camera_matrix' must be a 3x3"),
    ("camera_matrix", [[-5, 0, 400], [0, 600, 300], [0, 0, 1]], "floor.camera_matrix' must be"),
    ("homography", [[1, 2, 3], [2, 4, 6], [0, 0, 0]], "floor.homography' is singular"),
    ("homography", "identity", "floor.homography' must be a 3x3"),
    ("dist_coeffs", ["-0.2", 0, 0, 0], "floor.dist_coeffs' must be 4 or 5"),
    ("dist_coeffs", [-50.0, 0, 0, 0, 0], "floor.dist_coeffs'.*far outside"),
    ("image_wh", [800, -600], "floor.image_wh' must be"),
    ("rms_px", -1.0, "floor.rms_px' must be"),
    ("homography", None, "floor.homography' is missing"),
])
def test_bad_floor_section_names_the_file_and_field(tmp_path, calibrated, field, value, match):
    _, cal, _ = calibrated
    floor = cal.as_dict()
    if value is None:
        floor.pop(field)
    else:
        floor[field] = value
    path = _write(tmp_path, {"counts_per_cm": 69.0, "counts_per_deg": 10.0, "floor": floor})
    with pytest.raises(ValueError, match=match) as e:
        Calibration.load(path)
    assert path in str(e.value)
    with pytest.raises(ValueError, match="must be a JSON object"):
        Calibration.load(_write(tmp_path, {"counts_per_cm": 69.0, "counts_per_deg": 10.0, "floor": [1, 2]}))


def test_draw_grid_calibrated(calibrated):
    cam, cal, _ = calibrated
    robot, target = scene.Pose(60.0, 50.0, 0.0), (150.0, 110.0)
    f, t = scene.render(robot, target, camera=cam)
    g = plot_grid(t.robot_box, t.robot_center, t.target_center, floor=cal)
    assert g.calibrated and tuple(g.target_cell) == (g.robot_cell[0] - g.robot_offset[0], g.robot_cell[1] - g.robot_offset[1])
    assert g.centre_px(g.target_cell) == pytest.approx(t.target_center, abs=1e-6)
    img = draw_grid(f, g, t.target_center)
    assert img.shape == f.shape and not np.array_equal(img, f)
