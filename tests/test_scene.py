import numpy as np
import pytest

from hsp_lib.vision import scene
from hsp_lib.vision.scene import Pose, random_frame, render, sample_conditions


def test_frame_shape_and_determinism():
    a, ta = random_frame(7, "all")
    b, tb = random_frame(7, "all")
    c, _ = random_frame(8, "all")
    assert a.shape == (600, 800, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and ta.as_dict() == tb.as_dict()
    assert not np.array_equal(a, c)


def test_scale_and_box_match_the_rig():
    f, t = render(Pose(100, 80, 0), (40, 40))
    assert abs(t.px_per_cm - 800 / 210) < 1e-9
    x0, y0, x1, y1 = t.robot_box
    assert abs((x1 - x0) - 16 * t.px_per_cm) < 1e-6
    assert t.robot_center == pytest.approx(scene.cm_to_px(100, 80))


@pytest.mark.parametrize("heading", [0, 37, 90, 200, 300])
def test_heading_convention_clockwise_from_plus_x(heading):
    f, t = render(Pose(105, 80, heading), None)
    r = 8 * t.px_per_cm
    u = np.array([np.cos(np.deg2rad(heading)), np.sin(np.deg2rad(heading))])
    ahead = np.round(np.array(t.robot_center) + 0.6 * r * u).astype(int)
    behind = np.round(np.array(t.robot_center) - 0.7 * r * u).astype(int)
    b, g, rr = f[ahead[1], ahead[0]].astype(int)
    assert rr > 150 and g < 80 and b < 80            # the triangle's apex side is red
    assert f[behind[1], behind[0]].min() > 200        # behind the base is the white plate
    if heading == 90:
        assert ahead[1] > t.robot_center[1]            # 90 degrees faces down the image


def test_buckets_randomise_only_their_family():
    rng = np.random.default_rng(0)
    clean = sample_conditions(rng, "clean")
    assert clean == scene.Conditions(bucket="clean")
    g = sample_conditions(np.random.default_rng(1), "gain")
    assert 0.5 <= g.gain <= 1.5 and g.noise_sigma == 0 and g.floor_texture == "plain"
    s = sample_conditions(np.random.default_rng(2), "scale")
    assert 0.92 <= s.scale <= 1.08 and s.gain == 1.0
    with pytest.raises(ValueError, match="unknown randomisation bucket"):
        sample_conditions(rng, "fog")


def test_every_bucket_renders_objects_inside_the_image():
    for i, b in enumerate(scene.BUCKETS):
        f, t = random_frame(100 + i, b)
        for box in (t.robot_box, t.target_box):
            x0, y0, x1, y1 = box
            assert 0 <= x0 < x1 <= 800 and 0 <= y0 < y1 <= 600
        cx, cy = t.robot_center
        assert 0 <= cx < 800 and 0 <= cy < 600


def test_absent_objects_have_no_truth():
    f, t = render(None, None)
    assert t.robot_center is None and t.target_center is None and t.robot_box is None


def test_the_rendered_triangle_has_the_rigs_area():
    """The renderer draws the rig's triangle; its area is what the heading code expects (RIG.triangle_area_r2)."""
    from hsp_lib.vision.rig import RIG
    frame, truth = render(Pose(100, 80, 30), None)
    red = (frame[..., 2] > 150) & (frame[..., 1] < 100) & (frame[..., 0] < 100)
    r_px = RIG.robot_radius_cm * RIG.px_per_cm
    assert red.sum() == pytest.approx(RIG.triangle_area_r2 * r_px ** 2, rel=0.08)
    assert truth.px_per_cm == RIG.px_per_cm and frame.shape[1::-1] == RIG.image_wh
