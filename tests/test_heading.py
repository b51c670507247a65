import cv2
import numpy as np
import pytest

from hsp_lib.vision import scene, stress
from hsp_lib.vision.heading import METHODS, EdgeFit, angle_error, direction_correction, paper_heading, robust_heading
from hsp_lib.vision.rig import RIG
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


# ------------------------------------------------------------------ the edge fit (issue 14: occluders)

R_PX = RIG.robot_radius_cm * RIG.px_per_cm


def _triangle(t, hd):
    """The rig triangle's corners (apex, base, base) in px for a render's truth at heading ``hd``."""
    a = np.deg2rad(hd)
    u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    uv = np.array(RIG.triangle_uv)
    return np.array(t.robot_center) + R_PX * (uv[:, :1] * u + uv[:, 1:] * v)


def _line(img, p, q, colour, width):
    """A long straight line (a cable) through p and q."""
    d = (q - p) / np.linalg.norm(q - p)
    a, b = p - d * 300, p + d * 300
    cv2.line(img, tuple(int(x) for x in a), tuple(int(x) for x in b), colour, width, cv2.LINE_AA)
    return img


@pytest.mark.parametrize("hd", [37.0, 200.0, 301.0])
def test_a_corner_cut_off_by_a_cable_is_measured_from_the_seen_edges(hd):
    f, t = render(Pose(100, 80, hd), (40, 40))
    p = _triangle(t, hd)
    img = _line(f.copy(), p[1] + 0.3 * (p[0] - p[1]), p[1] + 0.45 * (p[2] - p[1]), (30, 30, 30), 6)
    # the blob's moments alone: refused, and the shape they would give is far off (the shifted centroid)
    m = robust_heading(img, t.robot_box, center=t.robot_center, fit=None)
    assert not m.found and "fit" not in m.checks["values"] and angle_error(m.refused_heading, hd) > 5
    r = robust_heading(img, t.robot_box, center=t.robot_center)
    v = r.checks["values"]
    assert r.found and v["fit"] == 1.0 and v["hidden_px"] > 0 and angle_error(r.heading, hd) < 1.0
    assert 0 < r.confidence <= 1 and len(r.corners) == 3
    assert angle_error(np.degrees(np.arctan2(*(np.array(r.apex) - t.robot_center)[::-1])), hd) < 3


@pytest.mark.parametrize("hd", [37.0, 301.0])
def test_a_leg_hidden_under_a_cable_is_refused(hd):
    f, t = render(Pose(100, 80, hd), (40, 40))
    p = _triangle(t, hd)
    r = robust_heading(_line(f.copy(), p[0], p[1], (30, 30, 30), 9), t.robot_box, center=t.robot_center)
    assert not r.found and r.refused and "leg" in r.reason, r.reason


@pytest.mark.parametrize("hd", [37.0, 200.0])
def test_a_red_cable_merged_with_the_triangle_is_refused(hd):
    f, t = render(Pose(100, 80, hd), (40, 40))
    p = _triangle(t, hd)
    c = p.mean(axis=0)
    img = _line(f.copy(), c, c + p[1] - p[2], (40, 40, 200), 5)       # across the axis, the triangle's colour
    r = robust_heading(img, t.robot_box, center=t.robot_center)
    assert not r.found and r.refused and "red outside" in r.reason, r.reason


@pytest.mark.parametrize("hd", [200.0, 301.0])
def test_an_unevenly_red_triangle_is_judged_by_its_outline(hd):
    # a highlight near a base corner: the redness moments are biased, the outline is not
    f, t = render(Pose(100, 80, hd), (40, 40))
    p = _triangle(t, hd)
    spot = np.zeros(f.shape[:2], np.float32)
    q = p[1] + 0.25 * (p[0] - p[1]) + 0.15 * (p[2] - p[1])
    cv2.circle(spot, tuple(int(x) for x in q), int(0.35 * R_PX), 1.0, -1)
    spot = cv2.GaussianBlur(spot, (0, 0), 4)
    img = np.clip(f + 160.0 * spot[..., None], 0, 255).astype(np.uint8)
    m = robust_heading(img, t.robot_box, center=t.robot_center, fit=None)
    assert m.found and angle_error(m.heading, hd) > 2.5             # the moments alone: a confident, biased answer
    r = robust_heading(img, t.robot_box, center=t.robot_center)
    assert r.checks["values"].get("fit") == 1.0
    assert not r.found or angle_error(r.heading, hd) < 1.5
    if not r.found:                                  # refused: the fit's checks say why
        assert r.refused and "plate inside" in r.reason, r.reason


@pytest.mark.parametrize("hd", [20.0, 340.0])
def test_a_triangle_cut_by_the_frame_border_is_measured_from_what_is_in_view(hd):
    f, t = render(Pose(2.5, 80, hd), (100, 40))                  # the plate's centre 2.5 cm from the left border
    assert not robust_heading(f, t.robot_box, center=t.robot_center, fit=None).found
    r = robust_heading(f, t.robot_box, center=t.robot_center)
    assert r.found and r.checks["values"]["fit"] == 1.0 and r.checks["values"]["hidden_px"] > 0
    assert angle_error(r.heading, hd) < 1.0


def test_a_whole_triangle_keeps_the_moments():
    rng = np.random.default_rng(21)
    for _ in range(12):
        robot, target, cond = sample_scene(rng, "clean")
        f, t = render(robot, target, cond)
        r = robust_heading(f, t.robot_box, center=t.robot_center)
        assert r.found and "fit" not in r.checks["values"], r.checks["values"]
        assert angle_error(r.heading, t.robot_heading) < 1.0


def test_occluder_family_training_seeds_no_wrong_heading_and_more_returned():
    # stress family frames from training seeds (never the held-out ones), true boxes
    errs = {}
    for fit in (None, EdgeFit()):
        e = []
        for sd in stress.training_seeds(40):
            fr = stress.render_family("occluder", sd)
            r = robust_heading(fr.frame, fr.truth.robot_box, center=fr.truth.robot_center, fit=fit)
            if r.found:
                e.append(angle_error(r.heading, fr.truth.robot_heading))
        errs[fit is not None] = np.array(e)
    assert len(errs[True]) > len(errs[False]) and errs[True].max() <= 3.0


def test_edge_fit_settings_are_checked():
    with pytest.raises(ValueError, match="support_min"):
        EdgeFit(support_min=1.5)
    with pytest.raises(ValueError, match="scale_range"):
        EdgeFit(scale_range=(1.2, 0.8))


@pytest.mark.parametrize("seed", [35, 88])
def test_a_highlighted_triangle_the_shape_checks_refuse_is_measured_by_its_outline(seed):
    # highlight-family frames of training seeds: the redness moments and the enclosing triangle
    # disagree (the check refuses); nothing hides the outline, and the fit measures it
    f = stress.render_family("highlight", seed)
    t = f.truth
    m = robust_heading(f.frame, t.robot_box, center=t.robot_center, fit=None)
    assert m.refused and "disagree" in m.reason, m.reason
    assert robust_heading(f.frame, t.robot_box, center=t.robot_center, fit=EdgeFit(refit_refused=False)).refused
    r = robust_heading(f.frame, t.robot_box, center=t.robot_center)
    assert r.found and r.checks["values"]["fit"] == 1.0 and r.checks["values"]["hidden_px"] == 0
    assert angle_error(r.heading, t.robot_heading) < 1.0


def test_no_enclosing_triangle_from_opencv_is_judged_without_it_not_a_crash(monkeypatch):
    """cv2.minEnclosingTriangle returns no triangle for some degenerate blobs (seen on a bright live
    frame, where it crashed the heading): the blob is then judged without it. Its fill check fails,
    so the moments' heading is not returned as is; the edge fit measures the outline instead."""
    f, t = render(Pose(100, 80, 40), None)
    assert "fit" not in robust_heading(f, t.robot_box, center=t.robot_center).checks["values"]
    monkeypatch.setattr(cv2, "minEnclosingTriangle", lambda pts: (0.0, None))
    r = robust_heading(f, t.robot_box, center=t.robot_center)
    assert r.checks["values"].get("fit") == 1.0          # the shape checks failed: the edge fit decided
    assert r.found and angle_error(r.heading, 40) < 1.0
