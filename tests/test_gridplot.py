import numpy as np
import pytest

from hsp_lib.vision.gridplot import correction, draw_grid, plot_centres, plot_grid, step_px
from hsp_lib.vision.scene import Conditions, Pose, render


def test_step_is_thirty_cm_in_px():
    for scale in (0.92, 1.0, 1.08):
        f, t = render(Pose(100, 80, 0), (30, 30), Conditions(scale=scale))
        assert step_px(t.robot_box) == pytest.approx(30 * t.px_per_cm, rel=1e-6)


def test_centres_are_referenced_to_the_target_and_inside_the_image():
    xs, ys, ix, iy = plot_centres((123.4, 456.7), 114.3)
    assert xs[ix] == pytest.approx(123.4) and ys[iy] == pytest.approx(456.7)
    assert np.allclose(np.diff(xs), 114.3) and np.allclose(np.diff(ys), 114.3)
    assert xs.min() > 0 and xs.max() < 800 and ys.min() > 0 and ys.max() < 600
    assert xs.min() - 114.3 <= 0 and xs.max() + 114.3 >= 800     # no centre left out
    assert ys.min() - 114.3 <= 0 and ys.max() + 114.3 >= 600
    assert len(xs) == 7 and len(ys) == 5        # 456.7 - 4 x 114.3 < 0: four rows above the target do not fit


@pytest.mark.parametrize("heading", [100.0, 3.0, 275.0])
def test_nearest_plot_and_corrections_on_a_render(heading):
    target = (40.0, 130.0)
    robot = Pose(target[0] + 2 * 30 + 4.0, target[1] - 30 - 6.0, heading)
    f, t = render(robot, target)
    g = plot_grid(t.robot_box, t.robot_center, t.target_center)
    assert g.robot_offset == (2, -1)
    assert g.robot_cell[0] - g.target_cell[0] == 2
    c = correction(g, heading)
    assert c.dx_cm == pytest.approx(-4.0, abs=0.05) and c.dy_cm == pytest.approx(6.0, abs=0.05)
    d = c.turn.direction_heading
    th = np.deg2rad(d)
    # after the turn and the move the robot sits on the centre facing a grid direction
    assert d % 90 == 0 and abs(c.turn.turn_deg) <= 45
    moved = np.array(t.robot_center) / t.px_per_cm + c.forward_cm * np.array([np.cos(th), np.sin(th)]) \
        + c.right_cm * np.array([-np.sin(th), np.cos(th)])
    assert moved == pytest.approx(np.array(g.nearest_center) / t.px_per_cm, abs=1e-6)
    if heading == 100.0:   # facing down: 6 cm further down is forward, 4 cm to image-left is the robot's right
        assert c.moves == [("forward", pytest.approx(6.0, abs=0.05)), ("right", pytest.approx(4.0, abs=0.05))]
        assert c.turn.turn == "left" and c.turn.turn_deg == pytest.approx(-10.0)
    img = draw_grid(f, g, t.target_center)
    assert img.shape == f.shape and not np.array_equal(img, f)


def test_bad_grid_input():
    with pytest.raises(ValueError, match="extent"):
        step_px((10, 10, 10, 10))
    with pytest.raises(ValueError, match="outside"):
        plot_centres((900, 10), 100.0)
