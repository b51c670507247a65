"""The robot link, the simulated robot behind a pty, the cameras, calibration and the live run."""
import json
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from hsp_lib.robot import protocol as P
from hsp_lib.robot.calibration import Calibration, fit_through_origin, run_calibration
from hsp_lib.robot.calibration import test_moves as calib_moves
from hsp_lib.robot.camera import CameraError, OpenCVCamera, SimCamera
from hsp_lib.robot.link import LinkLost, PortUnavailable, RobotLink, RobotNotResponding, RobotRefused, RobotRestarted
from hsp_lib.robot.live import LiveConfig, PoseUnknown, check_log, run_live
from hsp_lib.robot.simrobot import SimParams, SimRobot, SimRobotProcess

FAST = dict(reply_timeout_s=0.06, backoff_s=0.005, jitter_s=0.01)


def frame(seq, typ="M", payload=None, rid=1, session=0):
    """A host frame; M and S carry ``session`` (the in-process robots below boot into session 0)."""
    if typ == "M" and payload is None:
        payload = P.MovePacket(690, 0, 0, 255, 1, ("forward",)).encode()
    if typ in "MS":
        payload = f"{session:04X}" + (payload or "")
    return P.Frame(rid, seq, typ, payload or "").encode()


def replies(robot, line):
    return [P.decode(r) for r in robot.receive(line, time.monotonic())]


# ----------------------------------------------------------------------------- the robot's rules, in process
def test_sim_executes_each_sequence_once_and_acks_duplicates():
    r = SimRobot(SimParams(session=0, counts_per_cm=69, counts_per_deg=10, slip_sd=0, linear_noise_cm=0,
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
    r = SimRobot(SimParams(session=0, time_scale=1.0))
    assert replies(r, frame(1))[0].payload == "E"
    assert replies(r, frame(2))[0].payload == "B"          # a move while one runs
    bad = bytearray(frame(3)); bad[12] ^= 1
    n = replies(r, bytes(bad))
    assert [(f.type, f.seq, f.payload) for f in n] == [("N", 3, "C")]
    assert replies(r, frame(4, rid=2)) == []            # another robot's frame: silence
    assert replies(r, frame(5, "S"))[0].payload == "E"  # stop is accepted while moving
    assert r.state == "I" and r.status().rejected == 1


def test_sim_watchdog_stops_a_move_without_frames():
    r = SimRobot(SimParams(session=0, time_scale=1.0, watchdog_s=0.05))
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
    with pytest.raises(RobotNotResponding, match="loop://.*did not answer Q"):
        RobotLink("loop://", retries=2, **FAST)                         # opening reads the status
    link = RobotLink("loop://", retries=2, sync=False, **FAST)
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


@pytest.mark.slow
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


def test_stop_survives_a_robot_already_reaped_by_another_thread(sim, monkeypatch):
    """stop() after kill() in another thread (a timer ending the robot mid-run): while that thread is
    inside proc.wait(), poll() answers None although the child is gone and its pid reaped. stop()
    must still stop cleanly, not raise ProcessLookupError from signalling a pid that no longer exists."""
    os.kill(sim.pid, signal.SIGKILL)
    os.waitpid(sim.pid, 0)                                  # reaped, but Popen has not seen it
    monkeypatch.setattr(sim.proc, "poll", lambda: None)     # what poll() says while another thread waits
    assert sim.stop() is None                               # killed: no report written
    assert sim.proc.returncode is not None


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


@pytest.mark.parametrize("content,problem", [
    ([69, 10], "a calibration is a JSON object, got list"),
    ({"counts_per_cm": "69", "counts_per_deg": 10}, "field 'counts_per_cm' = '69' must be a number \\(str given\\)"),
    ({"counts_per_cm": True, "counts_per_deg": 10}, "field 'counts_per_cm' = True must be a number \\(bool given\\)"),
    ({"counts_per_cm": 69, "counts_per_deg": None}, "field 'counts_per_deg' = None must be a number"),
    ({"counts_per_cm": 69, "counts_per_deg": float("nan")}, "field 'counts_per_deg' = nan must be a finite number"),
    ({"counts_per_cm": 1e9, "counts_per_deg": 10}, "field 'counts_per_cm' = 1000000000.0 must be a finite number of counts in 0.5..1000"),
    ({"counts_per_deg": 10}, "calibration needs .*'counts_per_cm' is missing"),
    ({"counts_per_cm": 69, "counts_per_deg": 10, "source": 3}, "field 'source' must be a string"),
])
def test_bad_calibration_values_name_the_file_and_the_field(tmp_path, content, problem):
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(content))
    with pytest.raises(ValueError, match=f"{p}: {problem}"):
        Calibration.load(p)


def test_fit_through_origin_recovers_a_slope():
    m = np.array([10.0, 20.0, 30.0])
    k, se = fit_through_origin(m * 69.0, m)
    assert k == pytest.approx(69.0) and se == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="two finite"):
        fit_through_origin([1], [0.0])


# ----------------------------------------------------------------------------- calibration and live run on the simulator
@pytest.mark.slow
def test_calibration_recovers_the_hidden_constants_within_2_percent():
    params = SimParams(time_scale=40, seed=5, p_loss=0.1, p_ack_loss=0.1)
    cal, df, info, rep = run_calibration(sim=params, link_kw=FAST, moves=calib_moves(repeats=1))
    h = rep["hidden"]
    assert abs(cal.counts_per_cm / h["counts_per_cm"] - 1) < 0.02
    assert abs(cal.counts_per_deg / h["counts_per_deg"] - 1) < 0.02
    assert len(df) == len(calib_moves(repeats=1)) and rep["last_command"] == "S"


@pytest.mark.slow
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


@pytest.mark.slow
def test_cli_defaults_to_the_simulator(tmp_path):
    p = run_cli("--calibration", "table3", "--sim-time-scale", "50", "--out", str(tmp_path), "--json")
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["outcome"] == "reached" and out["log"] == str(tmp_path / "live_log.json")
    assert out["plan"] and set(out["plan"]) <= {"turn_left", "turn_right", "forward"}
    log = json.loads((tmp_path / "live_log.json").read_text())
    assert log["summary"]["outcome"] == "reached"
    from pathlib import Path

    from PIL import Image
    with Image.open(out["animation"]) as gif:  # the run as the camera saw it: one frame per pose at least
        assert Path(out["animation"]) == tmp_path / "live_run.gif"
        assert gif.n_frames >= len(log["trajectory"]) and gif.size == (400, 300)


@pytest.mark.slow
def test_cli_from_another_folder_uses_the_repositorys_files_and_says_where_its_log_is(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    elsewhere, out = tmp_path / "elsewhere", tmp_path / "out"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    p = subprocess.run([sys.executable, "-m", "hsp_lib.robot.live", "--sim-time-scale", "50", "--out", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=elsewhere, env=env)
    assert p.returncode in (0, 1), p.stderr[-2000:]  # the default calibration (notebook 06's file) was found
    lines = p.stdout.strip().splitlines()
    assert lines[0].startswith("live run: ") and lines[1].startswith("plan: ")
    assert set(lines[1][len("plan: "):].split(", ")) <= {"turn_left", "turn_right", "forward"}
    assert f"log: {out / 'live_log.json'}" in lines and f"animation: {out / 'live_run.gif'}" in lines
    assert list(elsewhere.iterdir()) == []  # nothing written into the current folder


def test_cli_refusals_name_what_is_missing_and_leave_no_earlier_gif(tmp_path, capsys):
    from hsp_lib.robot import live

    (tmp_path / "live_run.gif").write_bytes(b"GIF89a an earlier run")
    assert live.main(["--port", "/dev/ttyUSB9", "--out", str(tmp_path)]) == live.EXIT_FAILED
    err = capsys.readouterr().err
    assert "--port /dev/ttyUSB9 without --camera" in err and "real camera" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "live_run.gif").exists()  # the earlier run's GIF is not left beside this log
    assert json.loads((tmp_path / "live_log.json").read_text())["summary"]["outcome"] == "failed"
    assert live.main(["--calibration", str(tmp_path / "nosuch.json"), "--out", str(tmp_path)]) == live.EXIT_FAILED
    err = capsys.readouterr().err
    assert f"--calibration {tmp_path / 'nosuch.json'}: no such file" in err and "--calibration table3" in err
    assert "explicitly" not in err and len(err.strip().splitlines()) == 1
    assert live.DEFAULT_CALIBRATION.is_absolute() and live.DEFAULT_OUT.is_absolute()  # not from the current folder


@pytest.mark.slow
def test_cli_names_a_missing_port(tmp_path):
    p = run_cli("--port", "/dev/ttyNOSUCH", "--camera", "0", "--calibration", "table3", "--out", str(tmp_path))
    assert p.returncode == 2 and "/dev/ttyNOSUCH" in p.stderr and "Traceback" not in p.stderr


def test_sim_noise_is_of_the_papers_size():
    """Section 4.2: turns to about 3 degrees, linear moves to about 1 cm (95th percentiles here)."""
    p = SimParams(seed=9, time_scale=1e6, session=0)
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
    r = SimRobot(SimParams(session=0, time_scale=1.0))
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


@pytest.mark.slow
def test_cli_help_shows_every_default():
    p = run_cli("--help")
    assert p.returncode == 0
    text = " ".join(p.stdout.split())
    for default in ("results/runs/16x16/hsp-dqn/seed0", "results/calibration/calibration.json", "results/live/cli",
                    "(default: 1.0)", "(default: 0)"):
        assert default in text, default


def test_cli_default_output_folder_is_git_ignored():
    import subprocess
    p = subprocess.run(["git", "check-ignore", "-q", "results/live/cli/live_log.json"], cwd=os.path.dirname(__file__) + "/..")
    assert p.returncode == 0


@pytest.mark.slow
def test_cli_setup_failure_writes_the_log_over_a_stale_one(tmp_path):
    (tmp_path / "live_log.json").write_text(json.dumps({"summary": {"outcome": "reached"}}))
    p = run_cli("--model", str(tmp_path / "no_model"), "--calibration", "table3", "--out", str(tmp_path))
    assert p.returncode == 2 and "no_model" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    s = json.loads((tmp_path / "live_log.json").read_text())["summary"]
    assert s["outcome"] == "failed" and "no_model" in s["error"]


@pytest.mark.parametrize("sig, status, word", [("SIGTERM", 143, "SIGTERM"), ("SIGINT", 130, "Ctrl-C")])
@pytest.mark.slow
def test_cli_signal_stops_the_robot_and_writes_the_log(tmp_path, sig, status, word):
    import signal
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-m", "hsp_lib.robot.live", "--calibration", "table3", "--out", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pose_file, pose = tmp_path / "sim" / "pose.json", None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:      # wait until the robot is moving
        try:
            pose = json.loads(pose_file.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            pose = None
        if pose is not None and pose["moving"]:
            break
        time.sleep(0.05)
    assert p.poll() is None and pose is not None and pose["moving"], "the run never started moving the robot"
    p.send_signal(getattr(signal, sig))
    out, err = p.communicate(timeout=60)
    assert p.returncode == status, err[-2000:]
    assert word in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    saved = json.loads((tmp_path / "live_log.json").read_text())
    assert saved["summary"]["outcome"] == "failed" and saved["events"][-1]["ev"] == "exit"
    assert saved["events"][-1]["stop_acknowledged"]
    report = json.loads((tmp_path / "sim" / "report.json").read_text())
    assert report["last_command"] == "S" and not report["moving"]


# ----------------------------------------------------------------------------- two hosts, resets, refusals
class SharedChannel:
    """One in-process SimRobot on a TCP port that any number of hosts connect to (``socket://``);
    every reply goes to every host, as on a shared radio channel."""

    def __init__(self, params: SimParams):
        self.robot = SimRobot(params)
        self.scale = params.time_scale
        self.srv = socket.socket()
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(4)
        self.srv.setblocking(False)
        self.url = f"socket://127.0.0.1:{self.srv.getsockname()[1]}"
        self.lock = threading.Lock()
        self.done = False
        self.th = threading.Thread(target=self._serve, daemon=True)
        self.th.start()

    def now(self):
        return time.monotonic() * self.scale

    def _serve(self):
        import select as sel
        conns, readers = [], {}
        while not self.done:
            r, _, _ = sel.select([self.srv, *conns], [], [], 0.005)
            for s in r:
                if s is self.srv:
                    c, _ = self.srv.accept()
                    conns.append(c)
                    readers[c] = P.FrameReader()
                    continue
                data = s.recv(512)
                if not data:
                    conns.remove(s)
                    continue
                for ln in readers[s].feed(data):
                    with self.lock:
                        out = self.robot.receive(ln, self.now())
                    for rep in out:
                        for c in conns:
                            c.sendall(rep)
            with self.lock:
                self.robot.tick(self.now())
        for c in conns:
            c.close()
        self.srv.close()

    def close(self):
        self.done = True
        self.th.join(2)


def test_a_second_host_stops_the_first_hosts_move():
    """Host A starts a long move; host B opens the channel (reading the status) and stops it. Then A
    stops and moves again, so B's next stop carries a stale sequence (answered 'duplicate', or
    matched by A's own ACK of that sequence on the shared channel): it does not count, B reads the
    status, sees the robot moving and stops it for real. The robot ends idle both times."""
    ch = SharedChannel(SimParams(time_scale=1.0, session=0x0A0A, watchdog_s=5.0))
    try:
        a = RobotLink(ch.url, **FAST)
        assert a.move(["forward"], linear=9000, standby_ms=0).payload == "E"      # about 5 minutes of motion
        b = RobotLink(ch.url, **FAST)
        assert b.session == 0x0A0A and b.seq == a.seq
        b.stop()
        assert ch.robot.state == "I" and b.stats.resyncs == 0                     # B's first stop: executed
        a.stop()
        assert a.move(["forward"], linear=9000, standby_ms=0).payload == "E"      # B's sequence is stale now
        assert ch.robot.state == "M"
        b.stop()
        assert ch.robot.state == "I" and b.status().state == "I" and b.stats.resyncs == 1
        assert b.close() is True and a.close() is True
        # A's stop came after B's with the same sequence (not executed: the robot was idle, which A's
        # status check saw); B's second stop was re-sent once
        assert [e["type"] for e in ch.robot.executed][:4] == ["M", "S", "M", "S"]
    finally:
        ch.close()


def test_busy_robot_refusal_says_what_it_answered():
    ch = SharedChannel(SimParams(time_scale=1.0, session=1, watchdog_s=5.0))
    try:
        with RobotLink(ch.url, retries=2, **FAST) as link:
            link.move(["forward"], linear=9000, standby_ms=0)
            with pytest.raises(RobotRefused, match=r"refused M seq \d+ on all 3 tries.*N B \(busy: a move is running\) "
                                                   r"3 times") as e:
                link.move(["turn_left"], rotation=10)
            assert e.value.answers == {"B": 3}
            assert ch.robot.state == "M"
        assert ch.robot.state == "I"                                      # leaving the block stopped it
    finally:
        ch.close()


def test_after_a_reset_moves_raise_restarted_and_stops_still_stop(sim):
    """The simulated robot reset (SIGUSR1) mid-move boots into the next session: a move of the old
    session is refused N S and the link raises RobotRestarted (not re-sent); a stop re-reads the
    status and is executed in the new session."""
    with RobotLink(sim.port, **FAST) as link:
        s0 = link.session
        link.move(["forward"], linear=5000, standby_ms=0)
        sim.reset()
        time.sleep(0.1)
        with pytest.raises(RobotRestarted, match=f"session {s0:04X} -> {(s0 + 1) & 0xFFFF:04X}"):
            link.move(["forward"], linear=100, standby_ms=0)
        assert link.session == (s0 + 1) & 0xFFFF
        sim.reset()
        time.sleep(0.1)
        link.stop()
        assert link.stats.resyncs == 2 and link.status().state == "I"
        assert link.move(["forward"], linear=100, standby_ms=0).payload == "E"
        link.wait_idle()
    rep = sim.stop()
    assert rep["counts"]["resets"] == 2 and rep["counts"]["wrong_session"] == 2
    # the stop after the second reset found the robot idle (a reset stops the motors): nothing to execute
    assert [(e["type"], e["session"] - s0 & 0xFFFF) for e in rep["executed"]] == [("M", 0), ("M", 2), ("S", 2)]
