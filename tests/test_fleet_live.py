"""The fleet live run: its log's safety counts, bad input named, the CLI, and (slow) whole runs on the simulated fleet."""
import json

import numpy as np
import pytest

from hsp_lib.robot import floorsetup, live
from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.fleet_camera import FleetSimCamera
from hsp_lib.robot.fleet_cli import parse_list, parse_robots
from hsp_lib.robot.fleet_live import FleetLiveConfig, FleetLiveRun, check_fleet_log, sim_fleet_params


def test_log_counts_moves_without_a_fresh_pose_per_robot():
    ev = [{"ev": "pose", "robot": 1}, {"ev": "pose", "robot": 2}, {"ev": "move", "robot": 1},
          {"ev": "move", "robot": 2}, {"ev": "move", "robot": 2},            # robot 2 again, no pose of it since
          {"ev": "pose", "robot": 2}, {"ev": "move", "robot": 1},            # a pose of robot 2 is none of robot 1's
          {"ev": "exit", "stops": {"1": True, "2": False}}]
    log = check_fleet_log(ev)
    assert log["blind_moves"] == {"1": 1, "2": 1} and log["moves"] == {"1": 2, "2": 2}
    assert log["exit_logged"] and log["stops"] == {"1": True, "2": False}


def test_robots_targets_and_poses_are_parsed_or_refused_by_name():
    assert parse_robots("3") == [1, 2, 3] and parse_robots("4,7") == [4, 7]
    for text, msg in (("0", "must be 1..27"), ("2,2", "given twice"), ("1,40", "robot 40 is not a plate identity"),
                      ("two", "a number of robots")):
        with pytest.raises(ValueError, match=f"--robots {text}: .*{msg}"):
            parse_robots(text)
    assert parse_list(["1,2", "3,4"], 2, 2, "--targets", ()) == [(1.0, 2.0), (3.0, 4.0)]
    with pytest.raises(ValueError, match="--targets 1,2: 1 given for 2 robots"):
        parse_list(["1,2"], 2, 2, "--targets", ())
    with pytest.raises(ValueError, match="--sim-poses: entry 2 '3,4' must be 3"):
        parse_list(["1,2,3", "3,4"], 2, 3, "--sim-poses", ())
    with pytest.raises(ValueError, match="no default for 4 robots"):
        parse_list(None, 4, 2, "--targets", ((0, 0),) * 3)
    with pytest.raises(ValueError, match="3 robots but 2 start poses"):
        sim_fleet_params([1, 2, 3], [(0, 0, 0)] * 2)


class _Fleet:
    robot_ids = [1, 2]


class _Planner:
    shape = (7, 5)


@pytest.mark.parametrize("targets, msg", [({1: (0, 0)}, "targets name robots \\[1\\], the fleet is robots \\[1, 2\\]"),
                                          ({1: (0, 0), 2: (7, 1)}, "robot 2: target cell \\(7, 1\\) is outside the 7x5"),
                                          ({1: (3, 3), 2: (3, 3)}, "two robots have one target cell")])
def test_bad_targets_name_the_robot(targets, msg):
    with pytest.raises(ValueError, match=msg):
        FleetLiveRun(_Fleet(), None, None, _Planner(), targets, Calibration.table3("unit"), FleetLiveConfig())


def test_fleet_camera_refuses_a_hand_over_a_robot_not_in_the_fleet(tmp_path):
    with pytest.raises(ValueError, match="hand over robot 5, which is not in the fleet \\[1, 2\\]"):
        FleetSimCamera([tmp_path / "a", tmp_path / "b"], [1, 2], hand_robot=5)
    with pytest.raises(ValueError, match="2 pose files but 1 identities"):
        FleetSimCamera([tmp_path / "a", tmp_path / "b"], [1])


def test_live_cli_with_robots_refuses_bad_input_and_writes_its_log(tmp_path, capsys):
    assert live.main(["--robots", "1,1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "fleet run failed: --robots 1,1: a robot id is given twice" in err and str(tmp_path / "fleet_log.json") in err
    assert json.loads((tmp_path / "fleet_log.json").read_text())["summary"]["outcome"] == "failed"
    assert live.main(["--robots", "2", "--port", "/dev/null", "--out", str(tmp_path)]) == 2
    assert "--port /dev/null without --camera" in capsys.readouterr().err
    assert live.main(["--robots", "2", "--calibration", str(tmp_path / "none.json"), "--out", str(tmp_path)]) == 2
    assert f"--calibration {tmp_path / 'none.json'}: no such file" in capsys.readouterr().err


# ----------------------------------------------------------------------------- whole runs (slow)
@pytest.fixture(scope="module")
def fleet_setup():
    from hsp_lib.rl.training import load_model
    from hsp_lib.vision.detector import load_detector

    cal, cam, _ = floorsetup.live_floor(Calibration.load(floorsetup.DEFAULT_CALIBRATION), "floor", "hidden", 0, 8.0)
    net, _ = load_model(floorsetup.DEFAULT_MODEL, size=16)
    return cal, cam, net, load_detector()


def _run(fleet_setup, on_start=None, **faults):
    from hsp_lib.robot.fleet_camera import TruthMonitor
    from hsp_lib.robot.fleet_live import run_fleet_live

    cal, cam, net, det = fleet_setup
    sim = sim_fleet_params([1, 2], [(45.0, 45.0, 10.0), (165.0, 105.0, 170.0)], seed=3, time_scale=50.0, **faults)
    hold = {}

    def start(run, proc):
        hold["m"] = TruthMonitor(proc.pose_files).start()
        if on_start:
            on_start(run, proc)
    try:
        out = run_fleet_live(robot_ids=[1, 2], targets={1: (4, 3), 2: (1, 1)}, net=net, calibration=cal, detector=det,
                             sim=sim, sim_camera={"camera_model": cam}, on_start=start)
    finally:
        hold["m"].stop()
    return out, hold["m"]


@pytest.mark.slow
def test_two_robots_cross_the_floor_to_their_targets(fleet_setup):
    (summary, run, report), mon = _run(fleet_setup, p_loss=0.1, p_ack_loss=0.1)
    assert summary["outcome"] == "reached" and all(s["reached"] and s["stop_confirmed"] for s in summary["robots"].values())
    log = check_fleet_log(run.events)
    assert sum(log["blind_moves"].values()) == 0 and mon.collisions == 0 and mon.min_distance_cm > 16.0
    for k, r in enumerate((1, 2)):          # each robot executed exactly the moves sent to it, no other robot's
        rb = report["robots"][k]
        assert sum(e["type"] == "M" for e in rb["executed"]) == log["moves"][str(r)] and rb["last_command"] == "S"
        keys = [(e["session"], e["seq"]) for e in rb["executed"]]
        assert len(keys) == len(set(keys))
        true = np.array([rb["pose"]["x"], rb["pose"]["y"]])
        assert np.hypot(*(true - np.array(run.centre_of(summary["robots"][str(r)]["target"])))) < 15.0


@pytest.mark.slow
def test_a_robot_that_dies_is_named_and_its_stop_never_reported(fleet_setup):
    seen = []

    def kill_after_moves(run, proc):
        import threading
        seen.append(run)
        import time

        def watch():
            for _ in range(4000):
                if sum(1 for e in list(run.events) if e["ev"] == "move" and e["robot"] == 2) >= 2:
                    proc.switch(1, False)                  # robot 2 is the fleet's second robot
                    return
                time.sleep(0.005)
        threading.Thread(target=watch, daemon=True).start()

    from hsp_lib.robot.link import RobotNotResponding
    with pytest.raises(RobotNotResponding, match="robot 2") as e:
        _run(fleet_setup, on_start=kill_after_moves)
    assert e.value.robot_id == 2
    run = seen[0]
    assert run.stops == {1: True, 2: False} and run.failed_robot == 2 and run.outcome == "failed"
    assert sum(check_fleet_log(run.events)["blind_moves"].values()) == 0
    alive = run.sim_report["robots"][0]
    assert alive["state"] == "X" or alive["last_command"] == "S"       # the stop reported for robot 1 was executed
