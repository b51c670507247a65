"""Issue 14: the stress families, the heading's refusals, the target resolved by its known position,
and the live loop's rules about accepted headings."""
import math

import cv2
import numpy as np
import pytest

from hsp_lib.robot.camera import CameraError
from hsp_lib.robot.live import check_log
from hsp_lib.robot.session import PoseUnknown, Session, SessionConfig
from hsp_lib.vision import stress
from hsp_lib.vision.detector import Detection, Detections
from hsp_lib.vision.heading import robust_heading
from hsp_lib.vision.perception import auto_gain, perceive, resolve_by_position
from hsp_lib.vision.rig import RIG
from hsp_lib.vision.scene import Pose, render

R = RIG.robot_radius_cm * RIG.px_per_cm


# ----------------------------------------------------------------------------------------- families

@pytest.mark.parametrize("family", stress.FAMILIES)
def test_each_family_is_deterministic_from_its_seed(family):
    a, ta = stress.sample_family(family, 1_000_003)
    b, tb = stress.sample_family(family, 1_000_003)
    c, _ = stress.sample_family(family, 1_000_004)
    assert a.shape == (600, 800, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and ta.as_dict() == tb.as_dict()
    assert not np.array_equal(a, c)
    assert ta.robot_heading is not None and ta.target_center is not None


def test_families_draw_what_they_name():
    clean, _ = stress.sample_family("clean", 5)
    dark, _ = stress.sample_family("dark", 5)
    extreme, _ = stress.sample_family("dark_extreme", 5)
    assert np.median(dark) < 0.35 * np.median(clean) and np.median(extreme) < np.median(dark) + 1
    for fam, lo, hi in (("out_of_frame", 0.30, 0.50), ("out_of_frame_extreme", 0.50, 0.80)):
        for sd in range(5):
            f = stress.render_family(fam, sd)
            x0, y0, x1, y1 = f.truth.robot_box
            inside = (x1 - x0) * (y1 - y0) / (2 * R) ** 2     # the box past one border only
            assert lo <= f.info["out_fraction"] <= hi and inside < 1 - lo * 0.9
    look = stress.render_family("lookalike", 2)
    green = (look.frame[..., 1] > 120) & (look.frame[..., 2] < 110) & (look.frame[..., 0] < 110)
    n, _, st, _ = cv2.connectedComponentsWithStats(green.astype(np.uint8))
    assert sum(1 for i in range(1, n) if st[i, cv2.CC_STAT_AREA] > 1000) >= 1 + look.info["lookalikes"] - 1


def test_measuring_refuses_training_seeds():
    with pytest.raises(ValueError, match="held-out"):
        stress.stress_rows(None, ["clean"], seeds=[3])
    with pytest.raises(ValueError, match="below"):
        stress.training_seeds(10, stress.HELD_OUT_START - 5)
    with pytest.raises(ValueError, match="unknown stress family"):
        stress.family_scene("fog", 1)


# ------------------------------------------------------------------------------------ refusals

def _clean(heading=37.0):
    f, t = render(Pose(100, 80, heading), (40, 40))
    return f, t


def test_a_clean_rig_triangle_is_accepted_with_confidence():
    for hd in (0.0, 37.0, 133.0, 251.0):
        f, t = _clean(hd)
        r = robust_heading(f, t.robot_box, center=t.robot_center)
        assert r.found and not r.refused and abs((r.heading - hd + 180) % 360 - 180) < 1.0
        assert 0.3 < r.confidence <= 1.0
        assert abs(r.checks["values"]["apex_angle_deg"] - 36.87) < 2


def _cable(img, t, width=6, shift=-0.1, heading=37.0):
    """A dark line across the triangle's axis, ``shift`` R along the heading from the plate centre."""
    c = np.array(t.robot_center)
    u = np.array([np.cos(np.deg2rad(heading)), np.sin(np.deg2rad(heading))])
    d = np.array([-u[1], u[0]])
    a = c + shift * R * u - d * 200
    b = a + d * 400
    cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), (30, 30, 30), width)
    return img


def test_a_triangle_split_by_a_cable_is_refused_as_fragments_or_measured_whole():
    f, t = _clean(37.0)
    img = _cable(f.copy(), t)
    r = robust_heading(img, t.robot_box, center=t.robot_center, merge_pieces=False)
    assert r.heading is None and r.refused and "split" in r.reason, r.reason
    # the pieces' convex hull is the rig's triangle again: measured, and it must be right
    m = robust_heading(img, t.robot_box, center=t.robot_center)
    assert m.found and m.checks["values"]["merged"] == 2 and abs((m.heading - 37.0 + 180) % 360 - 180) < 3.0


def test_a_fragment_is_refused():
    f, t = _clean(37.0)
    img = _cable(f.copy(), t, width=int(0.6 * R), shift=0.5)       # a bar hides the apex: a fragment
    r = robust_heading(img, t.robot_box, center=t.robot_center)
    assert r.heading is None and r.refused, r.reason
    assert robust_heading(img, t.robot_box, check=None).heading is not None     # unchecked, it would answer


def test_a_wrong_shaped_triangle_is_refused():
    f, t = render(Pose(100, 80, 0.0), None)
    img = f.copy()
    c = np.array(t.robot_center)
    # paint an equilateral red triangle over the plate (the rig's is a narrow isosceles one)
    cv2.circle(img, tuple(int(v) for v in c), int(0.9 * R), (235, 235, 235), -1)
    pts = np.array([c + 0.75 * R * np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad([0, 120, 240])])
    cv2.fillPoly(img, [pts.astype(np.int32)], (40, 40, 200))
    r = robust_heading(img, t.robot_box, center=t.robot_center)
    assert r.refused and ("apex angle" in r.reason or "base / leg" in r.reason), r.reason


def test_a_triangle_off_the_plate_outline_is_refused():
    f, t = _clean(90.0)
    shifted = (t.robot_center[0] + 0.5 * R, t.robot_center[1])       # the box's plate centre elsewhere
    r = robust_heading(f, t.robot_box, center=shifted)
    assert r.refused and "plate centre" in r.reason, r.reason


def test_perception_reports_the_refusal_and_no_correction():
    f, t = _clean(37.0)
    img = _cable(f.copy(), t, width=int(0.6 * R), shift=0.5)       # the apex hidden: a fragment

    class Fixed:                      # a detector that finds the true boxes (the refusal is the heading's)
        def detect(self, frame, check=True):
            return Detections(Detection("robot", 0.9, t.robot_center, t.robot_box),
                              Detection("target", 0.9, t.target_center, t.target_box))
    p = perceive(img, Fixed())
    assert not p.heading.found and p.heading.refused and p.heading.refused_heading is not None
    assert not p.ok and p.correction is None and p.refusal.startswith("heading refused")
    q = perceive(f, Fixed())
    assert q.ok and q.confidence is not None and q.refusal == ""


def test_auto_gain_brightens_only_dim_frames():
    f, _ = _clean()
    same, g = auto_gain(f)
    assert g == 1.0 and same is f
    dim = (f * 0.2).astype(np.uint8)
    out, g = auto_gain(dim)
    assert g > 2 and 70 < np.median(out) < 110


# ------------------------------------------------------------------------------ known target

def test_several_targets_are_resolved_by_the_known_position():
    a = Detection("target", 0.8, (100.0, 100.0), (80, 80, 120, 120))
    b = Detection("target", 0.7, (400.0, 300.0), (380, 280, 420, 320))
    assert resolve_by_position([a, b], (395.0, 305.0)) is b
    assert resolve_by_position([a, b], (250.0, 200.0)) is None           # neither near: still not found

    class Two:
        def detect(self, frame, check=True):
            return Detections(Detection("robot", 0.9, t.robot_center, t.robot_box), None,
                              ["2 targets found"], {"robot": 1, "target": 2}, {"target": [a, b]})
    f, t = _clean()
    assert perceive(f, Two()).detections.target is None
    p = perceive(f, Two(), known_target=(402.0, 298.0))
    assert p.target_resolved and p.detections.target is b and p.grid is not None


def test_several_robots_are_resolved_by_the_robot_prior_only_when_one_is_near():
    f, t = _clean()
    r = Detection("robot", 0.9, t.robot_center, t.robot_box)
    decoy = Detection("robot", 0.6, (700.0, 500.0), (670, 470, 730, 530))

    class Two:
        def detect(self, frame, check=True):
            return Detections(None, Detection("target", 0.9, t.target_center, t.target_box),
                              ["2 robots found (scores 0.90, 0.60); ambiguous"], {"robot": 2, "target": 1},
                              {"robot": [r, decoy]})
    assert perceive(f, Two()).detections.robot is None
    near = (t.robot_center[0] + 20.0, t.robot_center[1] - 10.0)
    p = perceive(f, Two(), robot_prior=near)
    assert p.robot_resolved and p.detections.robot is r and p.ok
    assert not any("robots found" in n for n in p.notes)
    far = perceive(f, Two(), robot_prior=(t.robot_center[0] + 200.0, t.robot_center[1]))
    assert not far.robot_resolved and far.detections.robot is None and not far.ok


# ------------------------------------------------------------------------------- the live loop

class FakeLink:
    def __init__(self):
        self.sent = []

    def move(self, moves, **kw):
        self.sent.append(moves)

        class Reply:
            seq, payload = len(self.sent), "ok"
        return Reply()

    def wait_idle(self, timeout_s):
        pass

    def close(self):
        return True


class Script:
    """A detector + camera pair: each read gives the next scripted (heading or None) frame."""

    def __init__(self, headings, center=(400.0, 300.0)):
        self.headings, self.center, self.k = list(headings), center, 0
        f, _ = _clean()
        self.frame = f

    def read(self):
        self.k += 1
        if self.headings and self.headings[0] == "dropped":       # the camera gave no frame
            self.headings.pop(0)
            raise CameraError("scripted camera: frame dropped")
        return self.frame

    def close(self):
        pass


def _session(headings, center=(400.0, 300.0), **cfg):
    """A session on scripted frames; ``remeasure_frames`` 0 unless given (the scripts are short)."""
    cfg.setdefault("remeasure_frames", 0)
    cam = Script(headings, center)
    import hsp_lib.robot.session as S

    class Det:
        pass
    ses = Session(FakeLink(), cam, Det(), SessionConfig(**cfg))

    def fake_perceive(frame, det, method, grid=None, timings=None, known_target=None, floor=None):
        from hsp_lib.vision.heading import HeadingResult
        from hsp_lib.vision.perception import Perception
        h = cam.headings.pop(0)
        r = 8 * RIG.px_per_cm
        c = cam.center
        if h == "gone":                                        # the robot not in this frame at all
            return Perception(Detections(None, None))
        d = Detections(Detection("robot", 0.9, c, (c[0] - r, c[1] - r, c[0] + r, c[1] + r)), None)
        hr = HeadingResult(h, "robust", "" if h is not None else "refused: triangle split (1 more pieces)",
                           confidence=0.9 if h is not None else None)
        return Perception(d, hr)
    return ses, S, fake_perceive


def test_live_loop_remeasures_on_refusal_and_never_moves_on_an_unaccepted_heading(monkeypatch):
    ses, S, fp = _session([None, None, 90.0, 90.4])          # two refusals, then two agreeing frames
    monkeypatch.setattr(S, "perceive", fp)
    obs = ses.observe()
    assert obs.heading == pytest.approx(90.4) and not obs.tracked
    evs = [e["ev"] for e in ses.events]
    assert evs.count("heading_refused") == 2 and "heading_confirmed" in evs
    ses.move(["turn_right"], rotation=10, turn_deg=90.0)
    with pytest.raises(PoseUnknown):                          # no new pose yet: the next move is refused
        ses.move(["forward"], linear=10)
    assert check_log(ses.events)["blind_moves"] == 0 and check_log(ses.events)["refusals"] == 2


def test_a_robot_seen_but_refused_is_remeasured_with_more_frames_a_missing_one_is_not(monkeypatch):
    # 20 refused frames (a hand across the robot), then two agreeing ones: found within remeasure_frames
    ses, S, fp = _session([None] * 20 + [90.0, 90.2], perception_retries=3, remeasure_frames=30)
    monkeypatch.setattr(S, "perceive", fp)
    obs = ses.observe()
    assert obs.heading == pytest.approx(90.2) and not obs.tracked
    assert [e["ev"] for e in ses.events].count("remeasuring") == 1
    assert ses.events[-1]["ev"] == "pose" and ses.events[-1]["frames"] == 22
    # the same script with the old limit: no pose, no move
    ses2, S2, fp2 = _session([None] * 20 + [90.0, 90.2], perception_retries=3, remeasure_frames=0)
    monkeypatch.setattr(S2, "perceive", fp2)
    with pytest.raises(PoseUnknown, match="in 3 frames"):
        ses2.observe()
    # refused for longer than remeasure_frames: still PoseUnknown, after exactly that many frames
    ses3, S3, fp3 = _session([None] * 40, perception_retries=3, remeasure_frames=30)
    monkeypatch.setattr(S3, "perceive", fp3)
    with pytest.raises(PoseUnknown, match="in 30 frames"):
        ses3.observe()
    assert len(ses3.camera.headings) == 10
    # the robot wholly hidden for a while (a hand over all of it) is re-measured too
    ses4, S4, fp4 = _session(["gone"] * 10 + [90.0, 90.1], perception_retries=3, remeasure_frames=30)
    monkeypatch.setattr(S4, "perceive", fp4)
    assert ses4.observe().heading == pytest.approx(90.1)
    # a camera that gives no usable frame gives up after perception_retries (nothing to wait for)
    ses5, S5, fp5 = _session(["dropped"] * 40, perception_retries=3, remeasure_frames=30)
    monkeypatch.setattr(S5, "perceive", fp5)
    with pytest.raises(PoseUnknown, match="in 3 frames"):
        ses5.observe()
    assert "remeasuring" not in [e["ev"] for e in ses5.events] and len(ses5.camera.headings) == 37


def test_a_heading_contradicting_the_commanded_turn_needs_two_agreeing_frames(monkeypatch):
    # accepted 90; turned +90 (expect 180); a flipped frame (0) alone is not accepted; 181 is
    ses, S, fp = _session([90.0, 90.2, 0.5, 181.0])
    monkeypatch.setattr(S, "perceive", fp)
    ses.observe()
    ses.move(["turn_right"], rotation=10, turn_deg=90.0)
    obs = ses.observe()
    assert obs.heading == pytest.approx(181.0)
    assert [e for e in ses.events if e["ev"] == "heading_unconfirmed"][-1]["heading"] == pytest.approx(0.5)
    # two fresh frames that agree overrule the prediction (the turn really did not happen)
    ses2, S2, fp2 = _session([90.0, 90.2, 0.5, 0.8])
    monkeypatch.setattr(S2, "perceive", fp2)
    ses2.observe()
    ses2.move(["turn_right"], rotation=10, turn_deg=90.0)
    assert ses2.observe().heading == pytest.approx(0.8)
    # a contradicting heading that no second frame confirms: no pose, no move
    ses3, S3, fp3 = _session([90.0, 90.2, 0.5, 270.0, 5.0])
    monkeypatch.setattr(S3, "perceive", fp3)
    ses3.observe()
    ses3.move(["turn_right"], rotation=10, turn_deg=90.0)
    ses3.cfg.perception_retries = 3
    with pytest.raises(PoseUnknown, match="not moving blind"):
        ses3.observe()


def test_a_robot_at_the_edge_is_tracked_and_flagged(monkeypatch):
    x_edge = 20.0
    ses, S, fp = _session([90.0, 90.1] + [None] * 3, center=(x_edge, 300.0), perception_retries=3)
    monkeypatch.setattr(S, "perceive", fp)
    ses.observe()
    ses.move(["forward"], linear=10, shift_cm=(5.0, 0.0))      # 5 cm down the image (heading 90)
    obs = ses.observe()
    assert obs.tracked and obs.heading == pytest.approx(90.1)
    assert obs.center[1] == pytest.approx(300.0 + 5 * RIG.px_per_cm, abs=0.5)
    assert ses.events[-1]["ev"] == "pose_tracked"
    ses.move(["forward"], linear=10, shift_cm=(5.0, 0.0))
    log = check_log(ses.events)
    assert log["tracked_moves"] == 1 and log["blind_moves"] == 0
    with pytest.raises(PoseUnknown):                           # one tracked move at most, then measure
        cam_more = [None] * 3
        ses.camera.headings.extend(cam_more)
        ses.observe()
    # away from the edge, a robot seen far from where the commanded move should have put it, heading
    # refused, is not tracked
    ses2, S2, fp2 = _session([90.0, 90.1] + [None] * 3, center=(400.0, 300.0), perception_retries=3)
    monkeypatch.setattr(S2, "perceive", fp2)
    ses2.observe()
    ses2.move(["forward"], linear=10, shift_cm=(10.0, 0.0))
    with pytest.raises(PoseUnknown):
        ses2.observe()
    assert math.isclose(ses2.predicted[1], 90.1)


def test_a_partly_hidden_robot_where_the_move_put_it_is_tracked(monkeypatch):
    ses, S, fp = _session([90.0, 90.1] + [None] * 3, center=(400.0, 300.0), perception_retries=3)
    monkeypatch.setattr(S, "perceive", fp)
    ses.observe()
    ses.move(["turn_left"], rotation=10, turn_deg=-90.0)        # turned on the spot: seen where predicted
    obs = ses.observe()
    assert obs.tracked and obs.heading == pytest.approx(0.1) and obs.center == pytest.approx((400.0, 300.0))
    assert ses.events[-1]["ev"] == "pose_tracked" and ses.events[-1]["why"] == "partly hidden"


# ----------------------------------------------------------------------------------- the table

def test_stress_table_counts_flips_refusals_and_wrong_cells():
    import pandas as pd
    base = dict(family="occluder", frame_refused="", robot_detected=True, robot_tp=True, target_detected=True,
                target_tp=True, target_known_tp=True, err_cm=0.5, heading_returned=True, heading_refused=False,
                heading_err=1.0, correction=True, wrong_cell=False, wrong_direction=False, wrong_cell_rig_scale=False,
                ms=10.0, heading_err_unchecked=1.0, robot_tp_no_gain=True)
    rows = pd.DataFrame([base, dict(base, heading_err=170.0, heading_err_unchecked=170.0, wrong_direction=True),
                         dict(base, heading_returned=False, heading_refused=True, heading_err=np.nan,
                              correction=False, heading_err_unchecked=120.0),
                         dict(base, robot_detected=False, robot_tp=False, heading_returned=False, heading_err=np.nan,
                              correction=False, err_cm=np.nan, heading_err_unchecked=np.nan, robot_tp_no_gain=False)])
    t = stress.stress_table(rows).iloc[0]
    assert t.n == 4 and t.robot_recall == 0.75 and t.returned == 2 and t.flips == 1
    assert t.refused_headings == 1 and t.unchecked_flips == 2 and t.heading_max_deg == 170.0
    assert t.corrections == 2 and t.wrong_cell_or_dir == 0.5 and t.wrong_dir == 1
    g = stress.goals(stress.stress_table(rows)).iloc[0]
    assert not g.zero_flips and not g.recall_ok and not g["all"]


def test_stress_rows_on_clean_frames_with_the_shipped_detector():
    from hsp_lib.vision.detector import load_detector
    rows = stress.stress_rows(load_detector(), ["clean"], stress.held_out_seeds(3))
    t = stress.stress_table(rows).iloc[0]
    assert t.robot_recall == 1.0 and t.target_recall == 1.0 and t.flips == 0 and t.heading_max_deg < 3
    assert t.corrections == 3 and t.centre_err_cm_max < 2


def test_the_prediction_moves_on_the_floor_when_the_camera_is_calibrated():
    """A tracked pose is predicted from the commanded move in floor cm through the calibration (the
    heading is a floor heading); the one image scale would put it px away under a tilted lens."""
    from hsp_lib.vision.floorcal import FloorCalibration, floor_homography
    cam = scene_camera()
    grid_cm = np.random.default_rng(0).uniform([0, 0], [210, 157], (60, 2))
    cal = FloorCalibration(cam.matrix, cam.dist, floor_homography(cam.floor_to_px(grid_cm), grid_cm, cam.matrix, cam.dist))
    start = (30.0, 130.0)
    for floor in (cal, None):
        ses = Session(FakeLink(), Script([]), object(), SessionConfig(), floor=floor)
        ses.predicted, ses.pose_fresh = (tuple(cam.floor_to_px([start])[0]), 0.0), True
        ses.move(["forward"], linear=10, shift_cm=(150.0, 0.0))     # 150 cm along floor +x
        got = np.array(ses.predicted[0])
        want = cam.floor_to_px([(start[0] + 150.0, start[1])])[0]
        if floor is cal:
            assert got == pytest.approx(want, abs=0.3)
        else:
            assert np.hypot(*(got - want)) > 3.0


def scene_camera():
    from hsp_lib.vision import scene
    return scene.sample_camera(np.random.default_rng([5, 23]), tilt_min_deg=6.0, tilt_max_deg=8.0)


def test_a_frame_whose_perception_raises_gives_no_answer_and_is_logged(monkeypatch):
    ses, S, fp = _session([90.0, 90.2, 90.1])
    calls = []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise AttributeError("'NoneType' object has no attribute 'reshape'")
        return fp(*a, **k)
    monkeypatch.setattr(S, "perceive", flaky)
    assert ses.observe().heading == pytest.approx(90.2)
    errs = [e for e in ses.events if e["ev"] == "perception_error"]
    assert len(errs) == 1 and errs[0]["error"].startswith("AttributeError")
    assert check_log(ses.events)["perception_errors"] == 1


def test_plate_box_is_the_rigs_plate_on_the_floor():
    from hsp_lib.vision.floorcal import FloorCalibration, floor_homography
    from hsp_lib.vision.perception import plate_box
    cam = scene_camera()
    grid_cm = np.random.default_rng(0).uniform([0, 0], [210, 157], (60, 2))
    cal = FloorCalibration(cam.matrix, cam.dist, floor_homography(cam.floor_to_px(grid_cm), grid_cm, cam.matrix, cam.dist))
    for xy in ((10.0, 120.0), (105.0, 80.0), (200.0, 20.0)):
        x0, y0, x1, y1 = plate_box(cal, tuple(cam.floor_to_px([xy])[0]))
        ends = cal.to_floor([(x0, (y0 + y1) / 2), (x1, (y0 + y1) / 2), ((x0 + x1) / 2, y0), ((x0 + x1) / 2, y1)])
        assert np.hypot(*(ends[1] - ends[0])) == pytest.approx(RIG.robot_diameter_cm, abs=0.5)
        assert np.hypot(*(ends[3] - ends[2])) == pytest.approx(RIG.robot_diameter_cm, abs=0.5)


def test_the_target_is_confirmed_by_any_two_agreeing_frames_not_reset_by_a_lookalike():
    from types import SimpleNamespace

    from hsp_lib.robot.live import LiveConfig, LiveRun

    class FakeSession:
        def __init__(self, targets):
            self.targets, self.events, self.known_target = list(targets), [], None

        def sync(self):
            pass

        def observe(self, retries=None):
            t = self.targets.pop(0)
            grid = SimpleNamespace(step_px=114.0, shape=(7, 5), target_cell=(3, 2), robot_cell=(1, 1))
            return SimpleNamespace(perception=SimpleNamespace(grid=grid), target=t, frame=None)

        def event(self, ev, **kw):
            self.events.append({"ev": ev, **kw})

    def start(targets, retries=12):
        run = LiveRun.__new__(LiveRun)
        run.session, run.cfg, run.grid = FakeSession(targets), LiveConfig(perception_retries=retries), None
        run.start()
        return run
    # the target, a look-alike, the target again: confirmed (the look-alike in between does not reset it)
    run = start([(400.0, 300.0), (150.0, 420.0), (402.0, 299.0)])
    assert run.session.known_target == (402.0, 299.0) and run.target_center == (402.0, 299.0)
    assert [e["ev"] for e in run.session.events].count("target_unconfirmed") == 2
    # no two frames agree: no grid, no move
    with pytest.raises(PoseUnknown, match="target not found"):
        start([(400.0, 300.0), (150.0, 420.0), (600.0, 100.0)], retries=3)
