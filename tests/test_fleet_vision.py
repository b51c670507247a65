"""Several robots in one frame: the plate code, the fleet renderer, identities refused rather than guessed."""
import numpy as np
import pytest

from hsp_lib.vision import scene
from hsp_lib.vision.detector import Detection, load_detector
from hsp_lib.vision.fleet import FleetTracker, IdentityRefused, RobotView, check_roster, perceive_fleet
from hsp_lib.vision.fleet_scene import fleet_family_scene, render_fleet, render_fleet_scene
from hsp_lib.vision.heading import HeadingResult
from hsp_lib.vision.identity import PLATE_CODE, PlateCode, read_identity
from hsp_lib.vision.rig import RIG

R_PX = RIG.robot_radius_cm * RIG.px_per_cm
POSES = [scene.Pose(50, 50, 20), scene.Pose(120, 90, 200), scene.Pose(170, 40, 300)]


@pytest.fixture(scope="module")
def detector():
    return load_detector()


# ------------------------------------------------------------------------------------------ the code

def test_the_code_detects_every_single_misread_dot():
    words = set(PLATE_CODE.words)
    assert len(words) == 27 and list(PLATE_CODE.identities) == list(range(1, 28))
    for w in words:
        for k in range(len(w)):
            for s in range(PLATE_CODE.n_symbols):
                if s != w[k]:
                    assert w[:k] + (s,) + w[k + 1:] not in words     # one dot wrong: no identity
    assert PLATE_CODE.identity(PLATE_CODE.word(5)) == 5 and PLATE_CODE.identity((0, 0, 0, 1)) is None


def test_bad_identities_and_codes_name_the_problem():
    with pytest.raises(ValueError, match="plate identity must be an integer in 1..27"):
        PLATE_CODE.word(0)
    with pytest.raises(ValueError, match="plate identity"):
        PLATE_CODE.word(True)
    with pytest.raises(ValueError, match="sample_radius < dot_radius"):
        PlateCode(sample_radius=0.2)
    with pytest.raises(ValueError, match="identity 3 is on robots 0 and 1"):
        render_fleet(POSES[:2], [3, 3], None)
    with pytest.raises(ValueError, match="2 robots but 1 identities"):
        render_fleet(POSES[:2], [3], None)
    with pytest.raises(ValueError, match="roster names an identity twice"):
        check_roster([1, 1])
    with pytest.raises(ValueError, match="plate identity"):
        check_roster([40])
    with pytest.raises(ValueError, match="roster must be a collection"):
        check_roster("1,2")
    with pytest.raises(ValueError, match="frame is uniform"):
        perceive_fleet(np.zeros((600, 800, 3), np.uint8), None)
    frame, _ = render_fleet(POSES[:1], [3], None)
    with pytest.raises(ValueError, match="heading must be a finite angle"):
        read_identity(frame, (100, 100), float("nan"), R_PX)
    with pytest.raises(ValueError, match="plate radius"):
        read_identity(frame, (100, 100), 0.0, -1)


def test_a_plain_fleet_of_one_renders_the_single_robot_frame_byte_for_byte():
    robot, target, cond = scene.sample_scene(np.random.default_rng(4), "all")
    assert robot is not None
    a, ta = scene.render(robot, target, cond)
    b, tb = render_fleet([robot], [None], target, cond)
    assert np.array_equal(a, b) and tb.truth.as_dict() == ta.as_dict()
    c, _ = render_fleet([robot], [7], target, cond)
    assert not np.array_equal(a, c)                              # the code is drawn on the plate


@pytest.mark.parametrize("identity", [1, 14, 27])
def test_the_code_reads_back_at_the_true_pose(identity):
    frame, truth = render_fleet([scene.Pose(100, 80, 37)], [identity], None)
    r = truth.robots[0]
    got = read_identity(frame, r.center, r.heading, R_PX)
    assert got.identity == identity and got.reason == ""
    flipped = read_identity(frame, r.center, r.heading + 180, R_PX)   # a flipped heading reads no word
    turned = read_identity(frame, r.center, r.heading + 30, R_PX)
    assert flipped.identity is None and turned.identity is None
    plain, _ = render_fleet([scene.Pose(100, 80, 37)], [None], None)
    assert read_identity(plain, r.center, r.heading, R_PX).identity is None


def test_one_dot_painted_over_is_refused_not_read_as_another_robot():
    frame, truth = render_fleet([scene.Pose(100, 80, 37)], [9], None)
    r = truth.robots[0]
    p = PLATE_CODE.dot_centres(r.center, r.heading, R_PX)[1]
    other = np.array(PLATE_CODE.colours_bgr[(PLATE_CODE.word(9)[1] + 1) % 3], np.uint8)
    yy, xx = np.mgrid[0:frame.shape[0], 0:frame.shape[1]]
    frame = frame.copy()
    frame[(xx - p[0]) ** 2 + (yy - p[1]) ** 2 <= (0.16 * R_PX) ** 2] = other
    got = read_identity(frame, r.center, r.heading, R_PX)
    assert got.identity is None and "no identity" in got.reason


# ------------------------------------------------------------------------------------ the fleet

def test_three_robots_each_with_its_identity_and_heading(detector):
    frame, truth = render_fleet(POSES, [4, 11, 23], (90, 130))
    p = perceive_fleet(frame, detector, roster=[4, 11, 23])
    got = p.by_identity()
    assert sorted(got) == [4, 11, 23] and len(p.targets) == 1
    for r in truth.robots:
        v = p.robot(r.identity)
        assert v.ok and np.hypot(v.center[0] - r.center[0], v.center[1] - r.center[1]) < 3
        assert abs((v.heading.heading - r.heading + 180) % 360 - 180) < 2
    with pytest.raises(IdentityRefused, match="robot 5: not seen"):
        p.robot(5)


def test_an_identity_outside_the_roster_or_on_two_plates_is_refused(detector):
    frame, _ = render_fleet(POSES, [4, 11, 23], None)
    p = perceive_fleet(frame, detector, roster=[4, 11])
    assert sorted(p.by_identity()) == [4, 11]
    with pytest.raises(IdentityRefused, match="not in the fleet"):
        p.robot(23)
    # two plates with the same code (the renderer refuses that): robot 2's place pasted from a frame
    # where it carries code 4
    a, _ = render_fleet(POSES[:2], [4, 11], None)
    c, tc = render_fleet([POSES[1]], [4], None)
    x0, y0, x1, y1 = (int(v) for v in tc.robots[0].box)
    twice = a.copy()
    twice[y0 - 3:y1 + 3, x0 - 3:x1 + 3] = c[y0 - 3:y1 + 3, x0 - 3:x1 + 3]
    p2 = perceive_fleet(twice, detector)
    assert 4 not in p2.by_identity() and len(p2.robots) == 2
    with pytest.raises(IdentityRefused, match="identity 4 read on 2 robots"):
        p2.robot(4)


def test_a_swap_between_frames_is_refused(detector):
    tracker = FleetTracker()
    first, _ = render_fleet(POSES, [4, 11, 23], None)
    p1 = perceive_fleet(first, detector, tracker=tracker)
    assert sorted(p1.by_identity()) == [4, 11, 23]
    swapped, _ = render_fleet(POSES, [11, 4, 23], None)
    p2 = perceive_fleet(swapped, detector, tracker=tracker)
    assert sorted(p2.by_identity()) == [23]
    for i in (4, 11):
        with pytest.raises(IdentityRefused, match="swap"):
            p2.robot(i)


def _view(identity, x, y):
    d = Detection("robot", 0.9, (x, y), (x - R_PX, y - R_PX, x + R_PX, y + R_PX))
    return RobotView(d, HeadingResult(0.0, "robust"), None, identity)


def test_the_tracker_takes_expected_moves_and_refuses_jumps():
    cm = RIG.px_per_cm
    t = FleetTracker()
    t.check([_view(1, 100, 100), _view(2, 100 + 30 * cm, 100)])
    # robot 1 follows robot 2 into the cell it leaves: refused without the commanded moves ...
    v1, v2 = _view(1, 100 + 30 * cm, 100), _view(2, 100 + 60 * cm, 100)
    FleetTracker(last=dict(t.last), age=dict(t.age)).check([v1, v2])
    assert v1.identity is None and "swap" in v1.refusal and v2.identity == 2
    # ... and accepted with them
    v1, v2 = _view(1, 100 + 30 * cm, 100), _view(2, 100 + 60 * cm, 100)
    t.check([v1, v2], expected={1: (100 + 30 * cm, 100), 2: (100 + 60 * cm, 100)})
    assert (v1.identity, v2.identity) == (1, 2)
    jump = _view(1, 100 + 90 * cm, 100)
    t.check([jump])
    assert jump.identity is None and "cm from where it last was" in jump.refusal
    with pytest.raises(ValueError, match="max_move_cm must be a positive number"):
        FleetTracker(max_move_cm=0)


# ------------------------------------------------------------------------------- the stress families

def test_fleet_family_scenes_are_deterministic_and_apart():
    a = fleet_family_scene("shadow", 1_000_001)
    b = fleet_family_scene("shadow", 1_000_001)
    assert [(p.x, p.y, p.heading) for p in a.robots] == [(p.x, p.y, p.heading) for p in b.robots]
    assert a.identities == b.identities and len(set(a.identities)) == 3
    for i, p in enumerate(a.robots):
        for q in a.robots[i + 1:]:
            assert np.hypot(p.x - q.x, p.y - q.y) >= 30
    fa, _ = render_fleet_scene(a)
    fb, _ = render_fleet_scene(b)
    assert np.array_equal(fa, fb)
    with pytest.raises(ValueError, match="n_robots must be an integer"):
        fleet_family_scene("clean", 1, n_robots=0)


def test_fleet_stress_rows_on_a_few_frames(detector):
    from hsp_lib.vision.fleet_stress import fleet_rows, fleet_table
    with pytest.raises(ValueError, match="held-out"):
        fleet_rows(detector, ["clean"], seeds=[3])
    rows = fleet_rows(detector, ["clean"], seeds=range(1_000_000, 1_000_002), swaps=True)
    t = fleet_table(rows).iloc[0]
    assert t.robots == 6 and t.identity_recall == 1.0 and t.wrong_identities == 0
    assert t.swap_given == 0 and t.heading_p99_deg < 1.0


def test_the_code_leaves_the_heading_as_it_was():
    from hsp_lib.vision.heading import robust_heading
    for hd in (0.0, 73.0, 161.0, 295.0):
        plain, t = render_fleet([scene.Pose(100, 80, hd)], [None], None)
        coded, _ = render_fleet([scene.Pose(100, 80, hd)], [26], None)
        r = t.robots[0]
        a = robust_heading(plain, r.box, center=r.center)
        b = robust_heading(coded, r.box, center=r.center)
        assert a.found and b.found and abs((a.heading - b.heading + 180) % 360 - 180) < 0.2
        assert b.confidence > 0.3
