"""Several robots on one channel: the airtime model, protocol version 2's robot rules (reply echo,
emergency stop, id configuration) in process, and the host's Fleet over the simulated fleet behind
one pty."""
import threading
import time

import pytest

from hsp_lib.robot import airtime as AT
from hsp_lib.robot import protocol as P
from hsp_lib.robot.fleet import EStopIncomplete, Fleet, FleetError, FleetMoveError, configure_id
from hsp_lib.robot.link import RobotEStopped, RobotLink, RobotNotResponding, RobotRestarted
from hsp_lib.robot.simrobot import SimParams, SimRobot, SimRobotProcess

FAST = dict(reply_timeout_s=0.06, backoff_s=0.005, jitter_s=0.01)


# ----------------------------------------------------------------------------- airtime
def test_lora_airtime_matches_the_datasheet_formula_by_hand():
    # SF7, 250 kHz, CR 4/5, preamble 8, explicit header, CRC: Tsym 0.512 ms, preamble 12.25 Tsym;
    # 31 bytes: 8 + ceil((248 - 28 + 28 + 16) / 28) * 5 = 58 payload symbols -> 35.968 ms
    assert AT.lora_airtime_s(31) == pytest.approx(0.035968, abs=1e-9)
    # SF12, 125 kHz, 64 bytes, low-data-rate optimisation on (Tsym 32.768 ms > 16 ms):
    # 8 + ceil((512 - 48 + 44) / 40) * 5 = 73 symbols, + 12.25 -> 85.25 * 32.768 ms = 2793.472 ms
    assert AT.lora_airtime_s(64, sf=12, bw_hz=125e3) == pytest.approx(2.793472, abs=1e-9)
    assert AT.lora_airtime_s(64, sf=12, bw_hz=125e3, low_dr_opt=False) < 2.793472
    with pytest.raises(ValueError, match="0..255 bytes"):
        AT.lora_airtime_s(256)


def test_frame_sizes_and_the_budget_table():
    assert (AT.QUERY_BYTES, AT.STATUS_BYTES, AT.ACK_BYTES, AT.move_bytes(2)) == (14, 56, 19, 35)
    assert len(P.Frame(1, 1, "R", P.Status("I", True, 0, 0, 0, 0, 0).encode(), 0).encode()) == AT.STATUS_BYTES
    assert len(P.move_frame(1, 1, 0, P.MovePacket(1, 1, 0, 255, 1, ("forward", "turn_left")))) == AT.move_bytes(2)
    rows = {r["robots"]: r for r in AT.budget()}
    assert set(rows) == {1, 2, 3, 4, 10}
    one = rows[1]["per_robot_hz"]
    for n, r in rows.items():
        assert r["per_robot_hz"] == pytest.approx(one / n)             # polling shares the channel evenly
        assert r["per_robot_host_hz"] < r["per_robot_hz"]             # the UART adds to every exchange
    assert 6 < one < 7.5 and 0.6 < rows[10]["per_robot_hz"] < 0.75
    md = AT.budget_markdown(AT.budget())
    assert md.count("\n") == 2 + 5 and "| 10 |" in md
    # the controller's reply window covers the longest reply and the turnaround
    assert AT.lora_airtime_s(P.MAX_FRAME) + AT.TURNAROUND_S < 0.080


# ----------------------------------------------------------------------------- robot rules, in process
def _robot(**kw) -> SimRobot:
    return SimRobot(SimParams(session=0, time_scale=1.0, watchdog_s=5.0, **kw))


def _send(robot, frame: bytes):
    return [P.decode(r) for r in robot.receive(frame, time.monotonic())]


MOVE = P.MovePacket(9000, 0, 0, 255, 1, ("forward",))


def test_replies_echo_the_request_and_a_stop_to_one_robot_touches_no_other():
    a, b = _robot(robot_id=1, seed=1), _robot(robot_id=2, seed=2)
    for r in (a, b):
        f = P.move_frame(r.robot_id, 1, 0, MOVE)
        (ack,) = _send(r, f)
        assert (ack.robot_id, ack.payload, ack.echo) == (r.robot_id, "E", P.decode(f).crc)
    stop_a = P.stop_frame(1, 2, 0)
    assert [x.echo for x in _send(a, stop_a)] == [P.decode(stop_a).crc] and _send(b, stop_a) == []
    assert a.state == "I" and b.state == "M" and b.counts["foreign"] == 1
    # a move or stop to the broadcast id is no command at all: rejected, never executed
    for f in (P.Frame(P.BROADCAST, 3, "M", P.move_payload(0, MOVE)).encode(), P.Frame(P.BROADCAST, 3, "S", "0000").encode()):
        assert _send(a, f) == [] and _send(b, f) == []
    assert (a.state, b.state, len(a.executed), len(b.executed)) == ("I", "M", 2, 1)


def test_emergency_stop_latches_every_robot_until_its_own_stop():
    robots = [_robot(robot_id=i, seed=i) for i in (1, 2, 3)]
    for r in robots[:2]:
        _send(r, P.move_frame(r.robot_id, 1, 0, MOVE))
    for r in robots:
        assert _send(r, P.estop_frame(7)) == []                      # nobody answers the broadcast
        assert r.state == "X" and r.counts["estops"] == 1
    r = robots[0]
    (n,) = _send(r, P.move_frame(1, 2, 0, MOVE))
    assert (n.type, n.payload) == ("N", "X") and r.state == "X"
    assert _send(r, P.move_frame(1, 1, 0, MOVE))[0].payload == "D"   # the old move's retry: a duplicate, not run
    assert _send(r, P.stop_frame(1, 3, 0))[0].payload == "E" and r.state == "I"
    assert _send(r, P.move_frame(1, 4, 0, MOVE))[0].payload == "E" and r.state == "M"


def test_id_configuration_needs_the_serial_the_magic_and_a_commit_of_that_prepare():
    r, other = _robot(robot_id=1, serial=0x48530001), _robot(robot_id=1, serial=0x48530002)

    def cfg(seq, serial, new_id, crc=None):
        return P.Frame(P.BROADCAST, seq, "C", P.config_payload(serial, new_id, crc)).encode()
    prep = cfg(1, 0x48530001, 5)
    assert _send(other, prep) == []                                   # another serial: silence
    (a,) = _send(r, prep)
    assert (a.robot_id, a.payload, a.echo) == (1, "E", P.decode(prep).crc) and r.robot_id == 1
    assert _send(r, cfg(2, 0x48530001, 5, P.decode(prep).crc ^ 1))[0].payload == "F"   # not that prepare
    assert _send(r, cfg(3, 0x48530001, 6, P.decode(prep).crc))[0].payload == "F"       # not that id
    assert r.robot_id == 1
    com = cfg(4, 0x48530001, 5, P.decode(prep).crc)
    (a,) = _send(r, com)
    assert (a.robot_id, a.payload) == (5, "E") and r.robot_id == 5 and r.counts["configured"] == 1
    assert [(x.robot_id, x.payload) for x in _send(r, com)] == [(5, "D")]           # the commit's retry
    assert _send(r, P.Frame(1, 9, "Q").encode()) == [] and _send(r, P.Frame(5, 9, "Q").encode())[0].type == "R"
    # a stray frame: the magic is checked by decoding, a commit without a prepare is refused
    stray = P.Frame(P.BROADCAST, 5, "C", P.config_payload(0x48530002, 9, 0x1234)).encode()
    assert _send(other, stray)[0].payload == "F" and other.robot_id == 1
    assert _send(other, stray.replace(b"HSPID", b"HSPIX")) == [] and other.rejected == 1


# ----------------------------------------------------------------------------- the fleet over one pty
def _fleet_params(n=3, **kw):
    return [SimParams(robot_id=i + 1, seed=10 + i, time_scale=2.0, watchdog_s=5.0, **kw) for i in range(n)]


@pytest.fixture
def simfleet():
    s = SimRobotProcess(_fleet_params())
    yield s
    s.stop()


def test_fleet_moves_several_robots_at_once_and_stops_one_without_the_others(simfleet):
    with Fleet(simfleet.port, [1, 2, 3], **FAST) as fleet:
        acks = fleet.move_all({1: dict(moves=["forward"], linear=2000, standby_ms=0),     # 0.6 s of wall time
                               2: dict(moves=["turn_left"], rotation=1800, standby_ms=0),  # 0.75 s
                               3: dict(moves=["forward"], linear=9000, standby_ms=0)})
        assert {r: a.payload for r, a in acks.items()} == {1: "E", 2: "E", 3: "E"}
        st = fleet.status_all()
        assert [st[r].state for r in (1, 2, 3)] == ["M", "M", "M"]           # all three moving at once
        fleet[1].stop()
        st = fleet.status_all()
        assert (st[1].state, st[2].state, st[3].state) == ("I", "M", "M")
        done = fleet.wait_idle([2], poll_s=0.01)
        assert done[2].rotation == -1800 and fleet[3].status().state == "M"
        with pytest.raises(FleetError, match="robot 7 is not in this fleet") as e:
            fleet[7]
        assert e.value.robot_id == 7
        # a thread per robot: moves to several robots in flight at once over the one channel
        errors = []

        def drive(rid):
            try:
                for _ in range(3):
                    fleet[rid].move(["strafe_right"], linear=20, standby_ms=0)
                    fleet[rid].wait_idle(poll_s=0.01)
            except Exception as ex:                  # reported below
                errors.append(ex)
        fleet[3].stop()
        threads = [threading.Thread(target=drive, args=(r,)) for r in (1, 2, 3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert errors == [] and [fleet[r].status().lateral for r in (1, 2, 3)] == [60, 60, 60]
    rep = simfleet.stop()
    for r in rep["robots"]:
        moves = [e for e in r["executed"] if e["type"] == "M"]
        assert len({e["seq"] for e in moves}) == len(moves) and r["state"] == "I"     # each once, all stopped
        assert {e["robot_id"] for e in r["executed"]} == {r["robot_id"]}
    assert rep["collisions"] == 0


def test_emergency_stop_is_confirmed_robot_by_robot_and_blocks_moves_until_release(simfleet):
    with Fleet(simfleet.port, [1, 2, 3], **FAST) as fleet:
        fleet.move_all({r: dict(moves=["forward"], linear=9000, standby_ms=0) for r in (1, 2)})
        assert fleet.emergency_stop() == {1: "X", 2: "X", 3: "X"}
        assert {r: s.state for r, s in fleet.status_all().items()} == {1: "X", 2: "X", 3: "X"}
        with pytest.raises(RobotEStopped, match="robot 2: the fleet is emergency-stopped"):
            fleet.move(2, ["forward"], linear=10)
        with pytest.raises(RobotEStopped, match="robot 3: the move seq .* not sent"):
            fleet[3].move(["forward"], linear=10)                    # the link itself refuses to send it
        fleet.release()
        assert {r: s.state for r, s in fleet.status_all().items()} == {1: "I", 2: "I", 3: "I"}
        assert fleet.move(2, ["forward"], linear=10, standby_ms=0).payload == "E"
        # a robot that is off cannot confirm: the error names it, the others are confirmed
        simfleet.switch(2, False)
        with pytest.raises(EStopIncomplete, match="robot 3: RobotNotResponding") as e:
            fleet.emergency_stop(repeats=1)
        assert e.value.confirmed == {1: "X", 2: "X"} and list(e.value.unconfirmed) == [3] and e.value.robot_id == 3


def test_a_robot_switched_off_or_reset_holds_up_no_other(simfleet):
    with Fleet(simfleet.port, [1, 2, 3], retries=3, **FAST) as fleet:
        simfleet.switch(1, False)                       # robot 2 (fleet order 1) is off
        with pytest.raises(FleetMoveError, match="robot 2: RobotNotResponding") as e:
            fleet.move_all({r: dict(moves=["forward"], linear=50, standby_ms=0) for r in (1, 2, 3)})
        assert set(e.value.acks) == {1, 3} and set(e.value.errors) == {2} and e.value.robot_id == 2
        assert fleet.wait_idle([1, 3], poll_s=0.01)[3].linear == 50
        simfleet.switch(1, True)                        # it boots: a new session
        simfleet.reset(2)                               # and robot 3 resets
        time.sleep(0.05)
        with pytest.raises(RobotRestarted, match="robot 3 restarted"):
            fleet.move(3, ["forward"], linear=10, standby_ms=0)
        with pytest.raises(RobotRestarted, match="robot 2 restarted"):
            fleet.move(2, ["forward"], linear=10, standby_ms=0)
        assert fleet.move(1, ["forward"], linear=10, standby_ms=0).payload == "E"
        assert fleet.move(2, ["forward"], linear=10, standby_ms=0).payload == "E"
        assert {r: s.linear for r, s in fleet.wait_idle(poll_s=0.01).items()} == {1: 60, 2: 10, 3: 0}   # 3 reset: odometry 0


def test_a_robot_that_is_off_does_not_stall_another_driven_at_the_same_time(simfleet):
    """Robot 2 is off; one thread retries a move to it while another drives robot 1: robot 1's
    moves go on between robot 2's tries, and robot 2's thread fails alone, named."""
    with Fleet(simfleet.port, [1, 2, 3], retries=15, **FAST) as fleet:
        simfleet.switch(1, False)
        out: dict = {}

        def dead():
            try:
                fleet.move(2, ["forward"], linear=10, standby_ms=0)
            except RobotNotResponding as e:
                out["dead"] = (time.monotonic(), e.robot_id)

        def alive():
            for _ in range(5):
                fleet.move(1, ["forward"], linear=10, standby_ms=0)
                fleet[1].wait_idle(poll_s=0.005)
            out["alive"] = time.monotonic()
        threads = [threading.Thread(target=dead), threading.Thread(target=alive)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert out["dead"][1] == 2 and out["alive"] < out["dead"][0]        # robot 1 was done first
        assert fleet[1].status().linear == 50 and fleet.links[1].stats.timeouts == 0


def test_configuring_ids_of_unconfigured_robots_over_one_channel():
    """Three robots never configured all answer id 01: a query to 01 is answered by three at once,
    the replies collide, nobody hears any. Addressed by serial, each takes its id in turn."""
    params = [SimParams(robot_id=1, seed=20 + i, serial=0x48530001 + i, time_scale=20.0) for i in range(3)]
    with SimRobotProcess(params) as sim:
        link = RobotLink(sim.port, 1, sync=False, retries=2, **FAST)
        with pytest.raises(RobotNotResponding, match="robot 1 did not answer Q"):
            link.status()
        for i, new_id in ((1, 2), (2, 3)):
            assert configure_id(link, 0x48530001 + i, new_id).robot_id == new_id
        with pytest.raises(RobotNotResponding, match="did not answer C"):
            configure_id(link, 0x4853FFFF, 4)                      # no robot has that serial
        with pytest.raises(FleetError, match="id 03 is taken: a robot already answers it.*keeps id 02") as e:
            configure_id(link, 0x48530002, 3)                      # robot 2 may not become a second 3
        assert e.value.robot_id == 3
        assert configure_id(link, 0x48530002, 2).payload == "E"    # its own id again: no probe, harmless
        link.close(stop=False)
        with Fleet(sim.port, [1, 2, 3], **FAST) as fleet:
            assert fleet.robot_ids == [1, 2, 3]
            assert fleet.move(3, ["forward"], linear=30, standby_ms=0).payload == "E"
            assert [s.linear for s in fleet.wait_idle(poll_s=0.01).values()] == [0, 0, 30]
        rep = sim.stop()
    assert [r["robot_id"] for r in rep["robots"]] == [1, 2, 3] and rep["collisions"] >= 3


@pytest.mark.slow
def test_fleet_through_faults_moves_each_robot_exactly_once():
    params = [SimParams(robot_id=i + 1, seed=30 + i, time_scale=50.0, watchdog_s=5.0, p_loss=0.15, p_corrupt=0.05,
                        p_ack_loss=0.25) for i in range(3)]
    with SimRobotProcess(params) as sim:
        with Fleet(sim.port, [1, 2, 3], retries=30, seed=0, **FAST) as fleet:
            for _ in range(8):
                fleet.move_all({r: dict(moves=["forward"], linear=25, standby_ms=0) for r in (1, 2, 3)})
                fleet.wait_idle(poll_s=0.005)
            assert [s.linear for s in fleet.status_all().values()] == [200, 200, 200]
            retries = sum(link.stats.retries for link in fleet.links.values())
        rep = sim.stop()
    assert retries > 0
    for r in rep["robots"]:
        moves = [e for e in r["executed"] if e["type"] == "M"]
        assert len(moves) == 8 and len({e["seq"] for e in moves}) == 8 and r["odometry"][0] == 200
        assert r["counts"]["duplicates"] > 0 and not r["moving"]


def test_the_protocol_doc_prints_the_budget_this_module_computes():
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / "docs/protocol.md").read_text()
    assert AT.budget_markdown(AT.budget()) in doc
