"""Boxes on the floor: placement checks, the simulated robot's bump, the render and detection, the
planner's guarantee never to plan onto a blocked plot (over random box layouts), and the live run
with boxes (slow: it drives the simulated robot)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import rooms, zones
from hsp_lib.robot import planner
from hsp_lib.robot import protocol as P
from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.camera import hidden_camera_model
from hsp_lib.robot.live import Bump, LiveConfig, check_log, live_floor, run_live
from hsp_lib.robot.planner import Room
from hsp_lib.robot.simrobot import SimParams, SimRobot
from hsp_lib.vision import boxes, scene
from hsp_lib.vision.gridplot import plot_grid
from hsp_lib.vision.rig import RIG

ROOM = Room.of(16)
FAST = dict(reply_timeout_s=0.06, backoff_s=0.005, jitter_s=0.01)


# ----------------------------------------------------------------------------- the spec and the placements
@pytest.mark.parametrize("kw, field", [(dict(side_cm=0), "side_cm"), (dict(side_cm=31), "side_cm"),
                                       (dict(height_cm=-1), "height_cm"), (dict(bgr=(0, 0, 300)), "bgr"),
                                       (dict(side_shade=1.0), "side_shade")])
def test_bad_box_spec_names_the_field(kw, field):
    with pytest.raises(ValueError, match=f"box spec {field}"):
        boxes.BoxSpec(**kw)


@pytest.mark.parametrize("box, problem", [((5.0, 70.0), "off the floor"), ((100.0, 150.0), "off the floor"),
                                          ((155.0, 95.0), "target's plot"), ((50.0, 45.0), "robot's start plot"),
                                          (("a", 1), "a box is"), ((1.0,), "a box is"),
                                          ((float("nan"), 5.0), "finite")])
def test_bad_placements_get_one_error_naming_the_box(box, problem):
    good = (90.0, 70.0)
    with pytest.raises(ValueError, match=rf"boxes\[1\]: .*{problem}"):
        boxes.check_boxes([good, box], target_cm=(150.0, 100.0), start_cm=(45.0, 40.0))
    assert boxes.check_boxes([good], (150.0, 100.0), (45.0, 40.0)) == [good]


def test_open_session_refuses_a_box_on_the_start_before_starting_the_robot(tmp_path):
    sim = SimParams(x=45, y=40, boxes=boxes.to_json([(90.0, 70.0), (50.0, 40.0)]))
    with pytest.raises(ValueError, match=r"SimParams.boxes\[1\]: .*robot's start plot"):
        run_live(sim=sim, out_dir=tmp_path, target_cm=(150.0, 100.0), link_kw=FAST)
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "failed" and "SimParams.boxes[1]" in saved["summary"]["error"]


def test_json_round_trip_keeps_the_spec():
    spec = boxes.BoxSpec(side_cm=18.0, height_cm=5.0, bgr=(10, 200, 240))
    assert boxes.from_json(boxes.to_json([(1.0, 2.0)], spec)) == ([(1.0, 2.0)], spec)
    assert boxes.from_json("") == ([], boxes.BOX)


# ----------------------------------------------------------------------------- the bump
def test_a_straight_move_stops_at_the_box_and_a_move_past_it_does_not():
    b = [(90.0, 70.0)]                               # footprint 80..100 x 60..80
    x, y, bumped = boxes.stop_before(b, (60.0, 70.0), (90.0, 70.0), 8.0)
    assert bumped and 71.5 <= x <= 72.0 and y == 70.0            # the plate's rim at the face x = 80
    assert not boxes.disc_hits(b, (x, y), 8.0)
    assert boxes.stop_before(b, (60.0, 40.0), (120.0, 40.0), 8.0) == (120.0, 40.0, False)   # 12 cm clear of it


def test_the_simulated_robot_bumps_counts_it_and_publishes_it():
    r = SimRobot(SimParams(seed=3, x=60.0, y=70.0, heading=0.0, slip_sd=0, linear_noise_cm=0, lateral_cm_per_m=0,
                           drift_deg_per_m=0, boxes=boxes.to_json([(90.0, 70.0)])))
    m = r._plan("forward", P.MovePacket(int(30 * r.cpc), 0, 0, 255, 1, ("forward",)), 0.0)
    assert r.report()["counts"]["bumps"] == 1 and m.end[0] <= 72.0 and r.report()["bumps"][0]["move"] == "forward"
    r2 = SimRobot(SimParams(seed=3, x=60.0, y=40.0, heading=0.0, boxes=boxes.to_json([(90.0, 70.0)])))
    r2._plan("forward", P.MovePacket(int(30 * r2.cpc), 0, 0, 255, 1, ("forward",)), 0.0)
    assert r2.report()["counts"]["bumps"] == 0


# ----------------------------------------------------------------------------- the render and the detection
def _layout(rng, target, n):
    """``n`` boxes on distinct plots (cell centres from the target, jittered up to 3 cm), none on the
    target's plot, all on the floor."""
    cells = [(c, r) for c in range(-5, 6) for r in range(-5, 6) if (c, r) != (0, 0)]
    out = []
    for i in rng.permutation(len(cells)):
        c, r = cells[i]
        xy = (target[0] + 30 * c + rng.uniform(-3, 3), target[1] + 30 * r + rng.uniform(-3, 3))
        if not (25 <= xy[0] <= RIG.view_w_cm - 25 and 25 <= xy[1] <= RIG.view_h_cm - 25):
            continue                         # well inside the view of a tilted camera too
        boxes.check_boxes([xy], target)
        out.append(xy)
        if len(out) == n:
            break
    return out


@pytest.mark.parametrize("camera", ["perfect", pytest.param("hidden", marks=pytest.mark.slow)])
def test_the_camera_finds_each_box_on_its_own_plot(camera):
    cam = None if camera == "perfect" else hidden_camera_model(0)
    floor = None
    if cam is not None:                          # notebook 06's committed calibration of this very camera
        floor = live_floor(Calibration.load("results/calibration/calibration.json"), "floor", "hidden")[0].floor
    rng = np.random.default_rng(5)
    for trial in range(3):
        target = (rng.uniform(40, 170), rng.uniform(40, 120))
        bx = _layout(rng, target, 3)
        frame, truth = scene.render(None, target, camera=cam, overlay=boxes.overlay(bx, camera=cam))
        grid = plot_grid((0, 0, 16 * RIG.px_per_cm, 16 * RIG.px_per_cm), truth.target_center, truth.target_center,
                         floor=floor)
        found = boxes.detect(frame, grid)
        expect = sorted((grid.target_cell[0] + boxes.cell_of(b, target)[0], grid.target_cell[1] + boxes.cell_of(b, target)[1])
                        for b in bx)
        expect = [c for c in expect if 0 <= c[0] < grid.shape[0] and 0 <= c[1] < grid.shape[1]]
        assert found.blocked == expect, (trial, bx)
        for f, b in zip(sorted(found.footprints_cm), sorted(bx)):        # the footprint within 1.5 cm
            assert np.allclose(f, boxes.footprint(b), atol=1.5)


def test_no_boxes_no_blocked_plots():
    frame, truth = scene.render(scene.Pose(45, 40, 200), (150, 100))
    grid = plot_grid(truth.robot_box, truth.robot_center, truth.target_center)
    assert boxes.detect(frame, grid).blocked == []


# ----------------------------------------------------------------------------- the planner's guarantee
def _q(rng, kind):
    dist = gw.optimal_steps(16)
    if kind == "optimal":
        return -np.where(ROOM.goal, 0, dist[np.maximum(ROOM.nxt, 0)]).astype(float) - 1.0
    return rng.normal(size=(len(ROOM.states), 3))                   # a network with no idea


def test_bfs_steps_is_the_rooms_optimum_over_the_same_walls():
    rng = np.random.default_rng(0)
    for _ in range(5):
        walls = np.zeros((16, 16), bool)
        walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
        walls[rng.integers(1, 15, 40), rng.integers(1, 15, 40)] = True
        walls[14, 14] = False
        lay = rooms.Layout("live", 16, walls, (14, 14))
        allowed = ~walls[ROOM.states[:, 0], ROOM.states[:, 1]]
        mine = planner.bfs_steps(ROOM, allowed)
        ref = dict(zip(map(tuple, rooms.start_states(lay).tolist()), rooms.optimal_steps(lay).tolist()))
        for s, (x, y, d) in enumerate(ROOM.states.tolist()):
            assert mine[s] == ref.get((x, y, d), -1)


@pytest.mark.parametrize("name", ["guarded", "repair"])
def test_plans_never_enter_a_blocked_plot_over_random_box_layouts(name):
    """Random arenas, targets, box layouts, robot states and networks: every state a plan passes
    through is on a free plot of the real grid; the plan reaches the goal exactly when the free plots
    connect the robot to it; the guarded plan is no longer than the BFS optimum when it is repaired."""
    rng = np.random.default_rng(11)
    checked = reached = 0
    for trial in range(100):
        shape = (int(rng.integers(3, 9)), int(rng.integers(3, 7)))
        tc = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
        free = [c for c in np.ndindex(*shape) if c != tc]
        blocked = [free[i] for i in rng.choice(len(free), int(rng.integers(1, max(2, len(free) // 3))), replace=False)]
        starts = [c for c in free if c not in blocked]
        if not starts:
            continue
        rc = starts[int(rng.integers(len(starts)))]
        m = zones.to_virtual(16, rc, int(rng.integers(4)), tc)
        q = _q(rng, "optimal" if trial % 2 else "random")
        p = planner.plan_from(ROOM, q, m["state"], m["k"], tc, shape, name, blocked)
        s0 = ROOM.index(m["state"])
        allowed = planner.allowed_mask(ROOM, m["k"], tc, shape, blocked)
        dist = planner.bfs_steps(ROOM, allowed)
        assert p.reached == (dist[s0] > 0)
        visited = planner.path_states(ROOM, s0, p.actions[:-1] if p.reached else p.actions)
        for s in visited:
            x, y, _ = zones.to_real(16, ROOM.state(s), m["k"], tc)
            assert 0 <= x < shape[0] and 0 <= y < shape[1] and (x, y) not in blocked
        if p.reached:
            assert ROOM.goal[visited[-1], p.actions[-1]]
            reached += 1
            if name == "guarded" and p.repaired:
                assert len(p.actions) == dist[s0]
        checked += 1
    assert checked > 70 and reached > 30


def test_greedy_is_refused_on_a_floor_with_boxes_and_guarded_follows_a_valid_greedy_plan():
    q = _q(None, "optimal")
    m = zones.to_virtual(16, (0, 0), 0, (4, 3))
    with pytest.raises(ValueError, match="greedy.*box"):
        planner.plan_from(ROOM, q, m["state"], m["k"], (4, 3), (7, 5), "greedy", [(2, 2)])
    g = planner.plan_from(ROOM, q, m["state"], m["k"], (4, 3), (7, 5), "greedy")
    p = planner.plan_from(ROOM, q, m["state"], m["k"], (4, 3), (7, 5), "guarded", [(6, 4)])   # off its path
    assert g.greedy_valid and p.actions == g.actions and not p.repaired


def test_the_rotation_maps_the_boxes_into_the_virtual_room_and_a_source_is_pluggable():
    rng = np.random.default_rng(2)
    for _ in range(40):
        tc, rc, box = (tuple(int(v) for v in rng.integers(0, 7, 2)) for _ in range(3))
        if len({tc, rc, box}) < 3:
            continue
        k = zones.to_virtual(16, rc, 0, tc)["k"]
        allowed = planner.allowed_mask(ROOM, k, tc, (7, 7), [box])
        walls = planner.virtual_walls(ROOM, allowed)
        vx, vy = np.array(gw.goal_cell(16)) + zones.rotate(box[0] - tc[0], box[1] - tc[1], k)
        assert not walls[14, 14]
        if 1 <= vx <= 14 and 1 <= vy <= 14:          # the box's plot lies in the rotated virtual room
            assert walls[vx, vy]
            on_box = (ROOM.states[:, 0] == vx) & (ROOM.states[:, 1] == vy)
            assert on_box.sum() == 4 and not allowed[on_box].any()
            assert all(zones.to_real(16, ROOM.state(int(i)), k, tc)[:2] == box for i in np.flatnonzero(on_box))
        vr = np.array(gw.goal_cell(16)) + zones.rotate(rc[0] - tc[0], rc[1] - tc[1], k)
        assert not walls[vr[0], vr[1]]               # the robot's own plot is free

    class Source:
        seen = None

        def q_values(self, room, walls):
            Source.seen = walls
            return _q(None, "optimal")
    src = Source()
    assert planner.as_source(src) is src
    assert isinstance(planner.as_source(object()), planner.EmptyRoomNetwork)


# ----------------------------------------------------------------------------- the live run (simulated)
BOXES = [(90.0, 70.0), (120.0, 100.0)]


@pytest.mark.slow
def test_live_run_with_two_boxes_reaches_the_target_without_a_bump(tmp_path):
    cal, model, _ = live_floor(Calibration.load("results/calibration/calibration.json"), "floor", "hidden")
    s, run, rep = run_live(calibration=cal, out_dir=tmp_path, sim=SimParams(x=45, y=40, heading=200, time_scale=40),
                           target_cm=(150, 100), config=LiveConfig(planner="guarded"),
                           sim_camera=dict(camera_model=model), boxes=BOXES, link_kw=FAST)
    assert s["outcome"] == "reached" and s["bumps"] == 0 and rep["counts"]["bumps"] == 0
    assert len(s["blocked"]) == 2 and np.hypot(rep["pose"]["x"] - 150, rep["pose"]["y"] - 100) < 15
    cells = [e["cell"] for e in run.events if e["ev"] == "pose" and e["cell"] is not None]
    assert cells and not any(c in s["blocked"] for c in cells)
    assert check_log(run.events)["stop_acknowledged"] and rep["last_command"] == "S"


@pytest.mark.slow
@pytest.mark.parametrize("bumper", [True, False])
def test_a_bump_is_a_fault_the_session_reports_and_the_robot_is_stopped(tmp_path, bumper):
    """A run that does not look for boxes drives into one: the simulated bumper (or, without it, the
    camera seeing a move stop short) makes the session raise Bump; the robot is told to stop."""
    def no_bumper(run, proc):
        if not bumper:
            run.session.truth = None
    with pytest.raises(Bump, match="bumper" if bumper else "covered"):
        run_live(calibration=Calibration.table3("unit"), out_dir=tmp_path, target_cm=(150, 100), boxes=BOXES,
                 sim=SimParams(x=45, y=40, heading=200, time_scale=40), config=LiveConfig(detect_boxes=False),
                 link_kw=FAST, on_start=no_bumper)
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "failed" and "Bump" in saved["summary"]["error"]
    assert saved["summary"]["bumps"] == 1
    assert [e["source"] for e in saved["events"] if e["ev"] == "bump"] == ["bumper" if bumper else "camera"]
    assert saved["events"][-1]["ev"] == "exit" and saved["events"][-1]["stop_acknowledged"]
    rep = json.loads((tmp_path / "sim" / "report.json").read_text())
    assert rep["counts"]["bumps"] >= 1 and rep["last_command"] == "S" and not rep["moving"]


@pytest.mark.slow
def test_cli_refuses_a_box_on_the_target_naming_it(tmp_path):
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "hsp_lib.robot.live", "--out", str(tmp_path), "--calibration", "table3",
                        "--sim-box", "90", "70", "--sim-box", "150", "100"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "boxes[1]" in p.stderr and "target's plot" in p.stderr
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "failed" and "boxes[1]" in saved["summary"]["error"]


def _connected(shape, blocked, a, b) -> bool:
    seen, todo = {a}, [a]
    while todo:
        c = todo.pop()
        for d in planner.DIR_VEC:
            n = (c[0] + d[0], c[1] + d[1])
            if n not in seen and 0 <= n[0] < shape[0] and 0 <= n[1] < shape[1] and n not in blocked:
                seen.add(n)
                todo.append(n)
    return b in seen


def test_grid_plan_goes_round_boxes_the_zone_frame_cannot_and_never_onto_one():
    """The way round can leave the zone's quadrant (a wall of boxes across it): the BFS on the real
    grid finds it whenever the free plots connect robot and target, and never enters a blocked plot."""
    rng = np.random.default_rng(4)
    found = 0
    for _ in range(300):
        shape = (int(rng.integers(3, 8)), int(rng.integers(3, 6)))
        cells = list(np.ndindex(*shape))
        pick = rng.choice(len(cells), 2 + int(rng.integers(len(cells) // 2)), replace=False)
        tc, rc, blocked = cells[pick[0]], cells[pick[1]], [cells[i] for i in pick[2:]]
        d = int(rng.integers(4))
        acts = planner.grid_plan(shape, blocked, rc, d, tc)
        assert (acts is not None) == _connected(shape, set(blocked), rc, tc)
        if acts is None:
            continue
        found += 1
        st = (*rc, d)
        for a in acts:
            st = planner.grid_after(st[:2], st[2], a)
            assert 0 <= st[0] < shape[0] and 0 <= st[1] < shape[1] and st[:2] not in blocked
        assert st[:2] == tc
    assert found > 100
    # the bench's case: the target's left and upper plots blocked, the way in is from its right,
    # outside the zone's quadrant; the other quarter-turn that holds the robot (on the target's column) finds it
    shape, tc, rc, blocked = (7, 5), (5, 4), (5, 2), [(4, 3), (4, 4), (5, 3)]
    m = zones.to_virtual(16, rc, 1, tc)
    q = _q(None, "optimal")
    assert not planner.plan_from(ROOM, q, m["state"], m["k"], tc, shape, "guarded", blocked).reached
    others = planner.other_frames(16, rc, 1, tc)
    assert [o["k"] for o in others] == [3]
    p = planner.plan_from(ROOM, q, others[0]["state"], 3, tc, shape, "guarded", blocked)
    assert p.reached
    st = (*rc, 1)
    for a in p.actions:
        st = planner.grid_after(st[:2], st[2], a)
        assert st[:2] not in blocked
    assert st[:2] == tc
    assert planner.other_frames(16, (2, 1), 0, tc) == []        # strictly inside a quadrant: only the zone's frame


@pytest.mark.slow
def test_live_run_goes_round_boxes_that_wall_off_the_zones_quadrant(tmp_path):
    """Boxes on the target's left and upper plots, the robot up and to the left: no rotated virtual
    room holds a way in, so the run plans on the real grid's free plots and still arrives."""
    s, run, rep = run_live(calibration=Calibration.table3("unit"), out_dir=tmp_path, target_cm=(150, 100),
                           boxes=[(120.0, 100.0), (150.0, 70.0)], sim=SimParams(x=45, y=40, heading=200, time_scale=40),
                           config=LiveConfig(planner="guarded"), link_kw=FAST)
    assert s["outcome"] == "reached" and s["bumps"] == 0 and rep["counts"]["bumps"] == 0
    plans = [e for e in run.events if e["ev"] == "plan"]
    assert plans[0]["k"] == planner.GRID and s["mapping"]["k"] == planner.GRID
    cells = [e["cell"] for e in run.events if e["ev"] == "pose" and e["cell"] is not None]
    assert len(s["blocked"]) == 2 and not any(c in s["blocked"] for c in cells)
    assert np.hypot(rep["pose"]["x"] - 150, rep["pose"]["y"] - 100) < 15 and rep["last_command"] == "S"
