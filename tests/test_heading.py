import numpy as np
import pytest

from hsp_lib.vision import scene
from hsp_lib.vision.heading import METHODS, angle_error, direction_correction, paper_heading, robust_heading
from hsp_lib.vision.scene import Pose, render, sample_scene


def _sweep(method, buckets, n_per_bucket, seed, jitter=0.1):
    rng = np.random.default_rng(seed)
    errs = []
    for b in buckets:
        for hd in rng.uniform(0, 360, n_per_bucket):
            robot, target, cond = sample_scene(rng, b, heading=hd)
            f, t = render(robot, target, cond)
            x0, y0, x1, y1 = t.robot_box
            j = rng.uniform(-jitter, jitter, 4) * (x1 - x0)
            r = METHODS[method](f, (x0 + j[0], y0 + j[1], x1 + j[2], y1 + j[3]))
            errs.append(180.0 if r.heading is None else angle_error(r.heading, t.robot_heading))
    return np.array(errs)


def test_robust_heading_meets_goal_under_every_randomisation():
    e = _sweep("robust", scene.BUCKETS, 6, seed=11)
    assert e.mean() <= 1.0 and e.max() <= 3.0 and (e > 90).sum() == 0


def test_paper_heading_is_accurate_on_clean_frames():
    # The paper's method works on the frames it was made for (clean, box centred); an edge parallel
    # to an image axis makes the "first red pixel" slide along it, hence a few degrees at worst.
    e = _sweep("paper", ["clean"], 24, seed=12, jitter=0.0)
    assert e.mean() <= 1.0 and e.max() <= 6.0


def test_paper_stages_are_kept():
    f, t = render(Pose(100, 80, 123), (30, 30))
    r = paper_heading(f, t.robot_box, keep_stages=True)
    assert set(r.stages) == {"crop", "bilateral", "two_colour", "scan_points", "triangle"}
    two = r.stages["two_colour"]
    assert two.shape == r.stages["crop"].shape
    assert set(map(tuple, two.reshape(-1, 3))) <= {(0, 0, 255), (255, 255, 255)}
    assert angle_error(r.heading, 123) < 3 and len(r.corners) == 3


def test_robust_stages_and_corners():
    f, t = render(Pose(100, 80, 250), None)
    r = robust_heading(f, t.robot_box, keep_stages=True)
    assert {"crop", "mask", "fitted"} <= set(r.stages) and len(r.corners) == 3
    assert angle_error(r.heading, 250) < 1
    apex = np.array(r.apex) - np.array(t.robot_center)
    assert angle_error(np.degrees(np.arctan2(apex[1], apex[0])), 250) < 5


def test_plate_without_triangle_is_not_found():
    f, t = render(Pose(100, 80, 0), None, scene.Conditions(triangle_bgr=(235, 235, 235)))
    assert robust_heading(f, t.robot_box).heading is None


@pytest.mark.parametrize("fn", [paper_heading, robust_heading])
def test_bad_input_is_a_clear_error(fn):
    f, t = render(Pose(100, 80, 0), None)
    with pytest.raises(ValueError, match="greyscale"):
        fn(f[..., 0], t.robot_box)
    with pytest.raises(ValueError, match="dtype"):
        fn(f.astype(np.float32), t.robot_box)
    with pytest.raises(ValueError, match="box"):
        fn(f, (5, 5, 6, 6))
    with pytest.raises(ValueError, match="box"):
        fn(f, (np.nan, 0, 10, 10))
    with pytest.raises(ValueError, match="box"):
        fn(f, None)


@pytest.mark.parametrize("heading,direction,turn,side,steps", [
    (0, 0, 0.0, "none", 0), (1, 0, -1.0, "none", 0), (44, 0, -44.0, "left", 15), (46, 1, 44.0, "right", 15),
    (350, 0, 10.0, "right", 3), (-10, 0, 10.0, "right", 3), (181, 2, -1.0, "none", 0), (260, 3, 10.0, "right", 3),
    (135, 2, 45.0, "right", 15), (92.5, 1, -2.5, "left", 1)])
def test_direction_correction_figure22(heading, direction, turn, side, steps):
    d = direction_correction(heading)
    assert d.direction == direction and d.turn_deg == pytest.approx(turn)
    assert d.turn == side and d.n_turn_steps == steps
    assert angle_error(d.heading + d.turn_deg, d.direction_heading) < 1e-9
    assert d.region == int((heading % 360) // 90)


def test_direction_correction_rejects_nan():
    with pytest.raises(ValueError, match="heading"):
        direction_correction(float("nan"))
