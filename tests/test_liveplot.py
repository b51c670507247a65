"""The live run's figures on a floor-calibrated grid: cells as floor squares, the trajectory in floor cm."""
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from hsp_lib.robot import liveplot
from hsp_lib.vision import scene
from hsp_lib.vision.floorcal import FloorCalibration, floor_homography
from hsp_lib.vision.gridplot import plot_grid
from hsp_lib.vision.rig import RIG


@pytest.fixture(scope="module")
def rig():
    """A hidden real-rig camera (tilted, distorted) and its exact floor calibration (no rendering)."""
    cam = scene.sample_camera(np.random.default_rng([3, 23]), tilt_min_deg=6.0, tilt_max_deg=8.0)
    grid_cm = np.random.default_rng(0).uniform([0, 0], [210, 157], (60, 2))
    cal = FloorCalibration(cam.matrix, cam.dist, floor_homography(cam.floor_to_px(grid_cm), grid_cm, cam.matrix, cam.dist))
    return cam, cal


def _run(cam, cal, floor):
    """A finished run's view: the grid from the first frame, a track of poses with the simulator's truth."""
    robot, target = scene.Pose(50.0, 45.0, 90.0), (150.0, 100.0)
    frame, _ = scene.render(robot, target, camera=cam)
    px = cam.floor_to_px([(robot.x, robot.y), target])
    r = RIG.robot_radius_cm * RIG.px_per_cm
    g = plot_grid((px[0, 0] - r, px[0, 1] - r, px[0, 0] + r, px[0, 1] + r), tuple(px[0]), tuple(px[1]), floor=floor)
    true = np.array([(50.0, 45.0), (60.0, 45.0), (60.0, 75.0), (90.0, 75.0), (120.0, 100.0)])
    meas = cam.floor_to_px(true)
    traj = [{"x_px": float(x), "y_px": float(y), "true_x_cm": float(a), "true_y_cm": float(b)}
            for (x, y), (a, b) in zip(meas, true)]
    return SimpleNamespace(grid=g, last=SimpleNamespace(frame=frame), trajectory=traj), true, target


def test_trajectory_figure_is_in_floor_cm_when_the_grid_is_calibrated(rig):
    cam, cal = rig
    run, true, target = _run(cam, cal, cal)
    assert run.grid.calibrated
    fig = liveplot.trajectory_figure(run)
    ax = fig.axes[0]
    assert "floor" in ax.get_xlabel() and "floor" in ax.get_ylabel() and "calibration" in ax.get_title()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    measured = np.column_stack(lines["measured by the camera"].get_data())
    assert measured == pytest.approx(true, abs=0.2)               # the camera's px taken to the floor: the truth
    assert np.column_stack(lines["true (simulator)"].get_data()) == pytest.approx(true)
    labels = ax.get_legend_handles_labels()[1]
    assert {"target's plot", "start", "30 cm plots (on the floor)"} <= set(labels)
    rect = [p for p in ax.patches if p.get_label() == "target's plot"][0]
    assert rect.get_width() == pytest.approx(30.0) and rect.get_height() == pytest.approx(30.0)
    assert (rect.get_x() + 15, rect.get_y() + 15) == pytest.approx(target, abs=0.3)
    x0, x1 = ax.get_xlim()
    assert x0 < 10 and x1 > 200                                    # the whole floor the camera sees
    plt.close(fig)
    # scale mode (the paper's box step) through the same camera: the one image scale, and it is off
    box_run, _, _ = _run(cam, cal, None)
    fig = liveplot.trajectory_figure(box_run)
    ax = fig.axes[0]
    assert "image" in ax.get_xlabel() and "px/cm" in ax.get_title()
    measured = np.column_stack({ln.get_label(): ln for ln in ax.get_lines()}["measured by the camera"].get_data())
    assert np.abs(measured - true).max() > 2.0
    plt.close(fig)


def test_cells_are_floor_squares_drawn_through_the_calibration(rig):
    cam, cal = rig
    run, _, _ = _run(cam, cal, cal)
    g = run.grid
    for cell in ((0, 0), g.target_cell, (g.shape[0] - 1, g.shape[1] - 1)):
        poly = liveplot.cell_polygon(g, cell)
        f = cal.to_floor(poly.astype(float)) - (g.xs_cm[cell[0]], g.ys_cm[cell[1]])
        assert np.abs(f).max(axis=1) == pytest.approx(np.full(len(f), 15.0), abs=0.4)   # on the 30 cm square
    borders = liveplot.cell_borders(g)
    assert len(borders) == (g.shape[0] + 1) + (g.shape[1] + 1)
    bent = [b for b in borders if np.ptp(b[:, 0]) > 2 and np.ptp(b[:, 1]) > 2]
    assert bent                                                     # straight on the floor, bent in the image


def test_floor_view_undoes_the_tilt_and_the_lens(rig):
    cam, cal = rig
    robot, target = scene.Pose(70.0, 60.0, 30.0), (150.0, 100.0)
    tilted, _ = scene.render(robot, target, camera=cam)
    perfect, _ = scene.render(robot, target)
    ext = (0.0, 0.0, RIG.view_w_cm, RIG.view_h_cm)
    view = liveplot.floor_view(tilted, cal, ext, px_per_cm=RIG.px_per_cm).astype(float)
    ref = perfect[:view.shape[0], :view.shape[1]].astype(float)
    seen = view.min(axis=2) < 250                                  # where the camera sees the floor
    assert seen.mean() > 0.8
    raw = tilted[:view.shape[0], :view.shape[1]].astype(float)
    assert np.abs(view - ref)[seen].mean() < 0.5 * np.abs(raw - ref)[seen].mean()
