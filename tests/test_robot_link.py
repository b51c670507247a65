"""The robot link, the simulated robot behind a pty, the cameras, calibration and the live run."""
import json
import os
import socket
import threading
import time

import numpy as np
import pytest

from hsp_lib.robot import protocol as P
from hsp_lib.robot.calibration import Calibration, fit_through_origin, run_calibration
from hsp_lib.robot.calibration import test_moves as calib_moves
from hsp_lib.robot.camera import CameraError, OpenCVCamera, SimCamera
from hsp_lib.robot.link import LinkLost, PortUnavailable, RobotLink, RobotNotResponding
from hsp_lib.robot.live import LiveConfig, PoseUnknown, check_log, run_live
from hsp_lib.robot.simrobot import SimParams, SimRobot, SimRobotProcess

FAST = dict(reply_timeout_s=0.06, backoff_s=0.005, jitter_s=0.01)


def frame(seq, typ="M", payload=None, rid=1):
    if typ == "M" and payload is None:
        payload = P.MovePacket(690, 0, 0, 255, 1, ("forward",)).encode()
    return P.Frame(rid, seq, typ, payload or "").encode()


def replies(robot, line):
    return [P.decode(r) for r in robot.receive(line, time.monotonic())]


# ----------------------------------------------------------------------------- the robot's rules, in process
def test_sim_executes_each_sequence_once_and_acks_duplicates():
    r = SimRobot(SimParams(counts_per_cm=69, counts_per_deg=10, slip_sd=0, linear_noise_cm=0,
                           drift_deg_per_m=0, lateral_cm_per_m=0, time_scale=1000, heading=0, x=50, y=50))
    a = replies(r, frame(1))
    assert [(f.type, f.payload) for f in a] == [("A", "E")]
    r.tick(1e6)
    b = replies(r, frame(1))            # the retry after a lost ACK
    assert [(f.type, f.payload) for f in b] == [("A", "D")]
    r.tick(2e6)
    assert len(r.executed) == 1 and r.odo[0] == 690
    assert r.pose[0] == pytest.approx(60.0)   # 690 counts at 69 per cm = 10 cm forward, heading 0 = +x
    st = replies(r, frame(2, "Q"))[0].status()
    assert st.last_seq == 1 and st.seq_known and st.state == "I" and st.linear == 690


def test_sim_nacks_busy_corrupt_and_ignores_foreign_ids():
    r = SimRobot(SimParams(time_scale=1.0))
    assert replies(r, frame(1))[0].payload == "E"
    assert replies(r, frame(2))[0].payload == "B"          # a move while one runs
    bad = bytearray(frame(3)); bad[12] ^= 1
    n = replies(r, bytes(bad))
    assert [(f.type, f.seq, f.payload) for f in n] == [("N", 3, "C")]
    assert replies(r, frame(4, rid=2)) == []            # another robot's frame: silence
    assert replies(r, frame(5, "S"))[0].payload == "E"  # stop is accepted while moving
    assert r.state == "I" and r.status().rejected == 1


def test_sim_watchdog_stops_a_move_without_frames():
    r = SimRobot(SimParams(time_scale=1.0, watchdog_s=0.05))
    replies(r, frame(1, payload=P.MovePacket(9000, 0, 0, 255, 1, ("forward",)).encode()))
    r.tick(0.0)
    assert r.state == "M"
    time.sleep(0.08)
    r.tick(0.08)
    assert r.state == "W" and r.counts["watchdog_stops"] == 1
    x = r.pose[0]
    r.tick(5.0)
    assert r.pose[0] == x                               # the motors stay stopped


# ----------------------------------------------------------------------------- ports
def test_missing_port_names_the_port():
    with pytest.raises(PortUnavailable, match="/dev/ttyNOSUCH"):
        RobotLink("/dev/ttyNOSUCH")


def test_loop_url_without_a_robot_gives_not_responding():
    link = RobotLink("loop://", retries=2, **FAST)
    with pytest.raises(RobotNotResponding, match="loop://.*did not answer Q"):
        link.status()
    assert link.stats.timeouts == 3 and link.stats.stale_replies >= 3   # it heard its own frames, ignored them
    assert link.close() is False                                        # the stop was attempted and failed


@pytest.fixture
def sim():
    s = SimRobotProcess(SimParams(time_scale=50, seed=1))
    yield s
    s.stop()


def test_pty_open_is_exclusive(sim):
    with RobotLink(sim.port, **FAST) as a:
        assert a.sync().state == "I"
        with pytest.raises(PortUnavailable, match=sim.port):
            RobotLink(sim.port)


def test_retries_never_move_the_robot_twice():
    params = SimParams(time_scale=100, seed=2, p_loss=0.2, p_corrupt=0.05, p_ack_loss=0.4)
    with SimRobotProcess(params) as s:
        with RobotLink(s.port, retries=30, seed=0, **FAST) as link:
            link.sync()
            for _ in range(25):
                link.move(["forward"], linear=100, standby_ms=0)
                link.wait_idle(poll_s=0.005)
            st = link.wait_idle()
            stats = link.stats.as_dict()
        rep = s.stop()
    moves = [e for e in rep["executed"] if e["type"] == "M"]
    assert len(moves) == 25 and len({e["seq"] for e in moves}) == 25
    assert st.linear == 2500 == rep["odometry"][0]
    assert stats["retries"] > 0 and rep["counts"]["duplicates"] > 0      # ACKs were lost and retried
    assert rep["last_command"] == "S" and not rep["moving"]             # close() stopped it


def test_port_vanishing_gives_link_lost(sim):
    link = RobotLink(sim.port, **FAST)
    link.sync()
    sim.kill()
    with pytest.raises(LinkLost, match=sim.port):
        for _ in range(5):
            link.status()
    link.close()


def test_socket_url_talks_to_the_same_robot():
    robot = SimRobot(SimParams(time_scale=100))
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def serve():
        conn, _ = srv.accept()
        reader = P.FrameReader()
        with conn:
            while True:
                data = conn.recv(256)
                if not data:
                    return
                for ln in reader.feed(data):
                    for rep in robot.receive(ln, time.monotonic() * 100):
                        conn.sendall(rep)
    th = threading.Thread(target=serve, daemon=True)
    th.start()
    with RobotLink(f"socket://127.0.0.1:{port}", **FAST) as link:
        assert link.move(["turn_right"], rotation=450).payload == "E"
    th.join(2)
    srv.close()
    assert [e["type"] for e in robot.executed] == ["M", "S"]


# ----------------------------------------------------------------------------- cameras
def test_cameras_fail_with_the_source_named(tmp_path):
    with pytest.raises(CameraError, match="nosuch.mp4"):
        OpenCVCamera(str(tmp_path / "nosuch.mp4"))
    cam = SimCamera(tmp_path / "pose.json", (100, 100))
    with pytest.raises(CameraError, match="pose file"):
        cam.read()
    (tmp_path / "pose.json").write_text(json.dumps({"x": 50, "y": 50, "heading": 0}))
    assert cam.read().shape == (600, 800, 3)
    black = SimCamera(tmp_path / "pose.json", (100, 100), p_black=1.0)
    assert black.read().max() == 0


def test_calibration_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="notebook 06"):
        Calibration.load(tmp_path / "none.json")
    (tmp_path / "c.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        Calibration.load(tmp_path / "c.json")
    (tmp_path / "c.json").write_text(json.dumps({"counts_per_cm": -3, "counts_per_deg": 10}))
    with pytest.raises(ValueError, match="counts_per_cm"):
        Calibration.load(tmp_path / "c.json")
    c = Calibration.table3("unit")
    assert (c.counts_per_cm, c.counts_per_deg) == (69.0, 10.0)
    assert Calibration.load(c.save(tmp_path / "ok.json")) == c


def test_fit_through_origin_recovers_a_slope():
    m = np.array([10.0, 20.0, 30.0])
    k, se = fit_through_origin(m * 69.0, m)
    assert k == pytest.approx(69.0) and se == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="two finite"):
        fit_through_origin([1], [0.0])


# ----------------------------------------------------------------------------- calibration and live run on the simulator
def test_calibration_recovers_the_hidden_constants_within_2_percent():
    params = SimParams(time_scale=40, seed=5, p_loss=0.1, p_ack_loss=0.1)
    cal, df, info, rep = run_calibration(sim=params, link_kw=FAST, moves=calib_moves(repeats=1))
    h = rep["hidden"]
    assert abs(cal.counts_per_cm / h["counts_per_cm"] - 1) < 0.02
    assert abs(cal.counts_per_deg / h["counts_per_deg"] - 1) < 0.02
    assert len(df) == len(calib_moves(repeats=1)) and rep["last_command"] == "S"


def test_live_run_reaches_the_target_through_faults(tmp_path):
    params = SimParams(time_scale=40, seed=4, x=35, y=130, heading=123, p_loss=0.2, p_corrupt=0.05, p_ack_loss=0.25)
    cal = Calibration(*params.hidden(), "hidden")
    summary, run, rep = run_live(sim=params, calibration=cal, out_dir=tmp_path, target_cm=(180.0, 30.0),
                                 sim_camera=dict(p_drop=0.05, p_black=0.05, seed=1), link_kw=FAST)
    assert summary["outcome"] == "reached"
    true = rep["pose"]
    assert np.hypot(true["x"] - 180, true["y"] - 30) < 15         # on the target's 30 cm plot
    log = check_log(run.events)
    assert log["blind_moves"] == 0 and log["stop_acknowledged"]
    sent = [e for e in run.events if e["ev"] == "move"]
    executed = [e for e in rep["executed"] if e["type"] == "M"]
    assert len(executed) == len(sent) == len({e["seq"] for e in executed})   # each move executed exactly once
    assert rep["last_command"] == "S" and not rep["moving"]
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "reached" and saved["trajectory"]


def test_live_run_refuses_to_move_blind(tmp_path):
    params = SimParams(time_scale=40, seed=4)
    with pytest.raises(PoseUnknown, match="not moving blind"):
        run_live(sim=params, out_dir=tmp_path, sim_camera=dict(p_black=1.0), link_kw=FAST,
                 config=LiveConfig(perception_retries=3))
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "failed" and "PoseUnknown" in saved["summary"]["error"]
    assert not [e for e in saved["events"] if e["ev"] == "move"]
    assert saved["events"][-1]["ev"] == "exit" and saved["events"][-1]["stop_acknowledged"]


def test_port_vanishing_mid_run_saves_log_and_last_pose(tmp_path):
    def kill_later(run, proc):
        threading.Timer(0.6, proc.kill).start()
    with pytest.raises(LinkLost, match="/dev/pts/"):
        run_live(sim=SimParams(time_scale=2, seed=4, x=35, y=130), out_dir=tmp_path, link_kw=FAST,
                 target_cm=(180.0, 30.0), on_start=kill_later)
    saved = json.loads((tmp_path / "live_log.json").read_text())
    s = saved["summary"]
    assert s["outcome"] == "failed" and "LinkLost" in s["error"] and s["last_pose"]["x_px"] > 0
    assert saved["events"][-1]["ev"] == "exit" and not saved["events"][-1]["stop_acknowledged"]


# ----------------------------------------------------------------------------- the CLI for the robot PC
def run_cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "hsp_lib.robot.live", *args], capture_output=True, text=True, timeout=300)


def test_cli_defaults_to_the_simulator(tmp_path):
    p = run_cli("--calibration", "table3", "--sim-time-scale", "50", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["outcome"] == "reached"
    log = json.loads((tmp_path / "live_log.json").read_text())
    assert log["summary"]["outcome"] == "reached"
    from pathlib import Path

    from PIL import Image
    with Image.open(out["animation"]) as gif:  # the run as the camera saw it: one frame per pose at least
        assert Path(out["animation"]) == tmp_path / "live_run.gif"
        assert gif.n_frames >= len(log["trajectory"]) and gif.size == (400, 300)


def test_cli_names_a_missing_port(tmp_path):
    p = run_cli("--port", "/dev/ttyNOSUCH", "--camera", "0", "--calibration", "table3", "--out", str(tmp_path))
    assert p.returncode == 2 and "/dev/ttyNOSUCH" in p.stderr and "Traceback" not in p.stderr


def test_planner_repair_equals_greedy_where_greedy_works_and_fixes_the_rest():
    from hsp_lib.rl import gridworld as gw
    from hsp_lib.rl.training import load_model
    from hsp_lib.robot.live import LiveRun
    net, _ = load_model("results/runs/16x16/hsp-dqn/seed0")
    greedy_run = LiveRun(None, None, None, net, Calibration.table3(), LiveConfig(planner="greedy"))
    repair_run = LiveRun(None, None, None, net, Calibration.table3(), LiveConfig(planner="repair"))
    failed = 0
    for st in gw.start_states(16)[::7]:
        g_plan, g_ok, _ = greedy_run.rollout(tuple(st))
        r_plan, r_ok, repaired = repair_run.rollout(tuple(st))
        assert r_ok
        if g_ok and not repaired:
            assert r_plan == g_plan
        failed += not g_ok
        # the repaired plan really reaches the goal in the virtual room without revisiting a state
        s = int(gw.state_index(16, np.array([st]))[0])
        seen = {s}
        for a in r_plan[:-1]:
            s = int(repair_run.nxt[s, a])
            assert s not in seen
            seen.add(s)
        assert repair_run.goal[s, r_plan[-1]]
    assert failed > 0          # the model (92.95 % greedy) has failing starts among these


def test_planner_keeps_the_plan_on_the_real_grid():
    """A regression of the reliability bench: robot on the top row facing up, target two rows down;
    the greedy plan starts with 'forward' off the arena, into its wall, for ever."""
    from hsp_lib.rl import zones
    from hsp_lib.rl.training import load_model
    from hsp_lib.robot.live import LiveRun
    from hsp_lib.vision.gridplot import plot_grid
    net, _ = load_model("results/runs/16x16/hsp-dqn/seed0")
    run = LiveRun(None, None, None, net, Calibration.table3())
    d, c = 60.64, (377.4, 72.6)
    run.grid = plot_grid((c[0] - d / 2, c[1] - d / 2, c[0] + d / 2, c[1] + d / 2), c, (150, 300))
    assert run.grid.shape == (7, 5) and run.grid.target_cell == (1, 2) and run.cell_of(c) == (3, 0)
    m = zones.to_virtual(16, (3, 0), 3, run.grid.target_cell)
    inside = run.inside_mask(m["k"])
    s0 = int(gw_index(m["state"]))
    run.cfg.planner = "greedy"
    g_plan, g_reached, _, g_valid = run.search(s0, run.q_all(), inside)
    assert g_reached and not g_valid and g_plan[0] == 2          # reaches in the virtual room, leaves the real one
    run.cfg.planner = "repair"
    plan, reached, repaired, _ = run.search(s0, run.q_all(), inside)
    assert reached and repaired
    s = s0
    for a in plan[:-1]:                                          # every step stays on a real plot
        s = int(run.nxt[s, a])
        x, y, _ = zones.to_real(16, tuple(int(v) for v in run.states[s]), m["k"], run.grid.target_cell)
        assert 0 <= x < 7 and 0 <= y < 5
    assert run.goal[s, plan[-1]]
    cov = run.coverage((7, 5))
    assert cov["repair_reaches"] == cov["situations"] == 35 * 34 * 4 and cov["greedy_valid"] < cov["situations"]


def gw_index(state):
    from hsp_lib.rl import gridworld as gw
    return gw.state_index(16, np.array([state]))[0]


def test_unknown_planner_is_refused():
    from hsp_lib.rl.agent import QNetwork
    from hsp_lib.robot.live import LiveRun
    with pytest.raises(ValueError, match="planner"):
        LiveRun(None, None, None, QNetwork(16), Calibration.table3(), LiveConfig(planner="astar"))


def test_sim_noise_is_of_the_papers_size():
    """Section 4.2: turns to about 3 degrees, linear moves to about 1 cm (95th percentiles here)."""
    p = SimParams(seed=9, time_scale=1e6)
    r = SimRobot(p)
    cpc, cpd = p.hidden()
    turn_err, line_err = [], []
    for i in range(300):
        x0, y0, h0 = r.pose
        r.pose = [105.0, 78.0, h0]
        replies(r, frame(2 * i + 1, payload=P.MovePacket(0, int(round(90 * cpd)), 0, 255, 1, ("turn_right",)).encode()))
        r.tick(1e9 * (2 * i + 1))
        turn_err.append(abs((r.pose[2] - h0 - 90 + 180) % 360 - 180))
        x0, y0, h0 = r.pose
        replies(r, frame(2 * i + 2, payload=P.MovePacket(int(round(30 * cpc)), 0, 0, 255, 1, ("forward",)).encode()))
        r.tick(1e9 * (2 * i + 2))
        ex = x0 + 30 * np.cos(np.radians(h0))
        ey = y0 + 30 * np.sin(np.radians(h0))
        line_err.append(np.hypot(r.pose[0] - ex, r.pose[1] - ey))
    t95, l95 = np.percentile(turn_err, 95), np.percentile(line_err, 95)
    print(f"95th percentile: turn {t95:.2f} deg, line {l95:.2f} cm")
    assert 1.5 < t95 < 4.0, t95
    assert 0.5 < l95 < 1.5, l95


def test_sim_odometry_counts_a_move_cut_short():
    r = SimRobot(SimParams(time_scale=1.0))
    replies(r, frame(1, payload=P.MovePacket(6900, 0, 0, 255, 1, ("forward",)).encode()))
    t0 = r.motion.t0
    half = t0 + 0.5 * r.motion.duration
    r.tick(half)
    assert [P.decode(x).payload for x in r.receive(frame(2, "S"), half)] == ["E"]
    st = r.status()
    assert st.state == "I" and 3000 < st.linear < 3900       # about half of the 6900 counts, not all of them


def test_sim_ends_when_its_host_is_killed():
    import signal
    import subprocess
    import sys
    host = subprocess.Popen([sys.executable, "-c", "from hsp_lib.robot.simrobot import SimRobotProcess; import time; "
                             "s = SimRobotProcess(); print(s.pid, flush=True); time.sleep(60)"],
                            stdout=subprocess.PIPE, text=True)
    pid = int(host.stdout.readline())
    os.kill(host.pid, signal.SIGKILL)
    host.wait(5)
    host.stdout.close()

    def alive():
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().split(")")[-1].split()[0] != "Z"
        except FileNotFoundError:
            return False
    deadline = time.monotonic() + 5
    while alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive()
