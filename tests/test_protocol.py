"""The wire format against its golden vectors (shared with the firmware tests) and an independent CRC."""
import binascii
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hsp_lib.robot import protocol as P

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = json.loads((ROOT / "data/protocol/golden_vectors.json").read_text())


def test_golden_file_is_what_the_script_writes(tmp_path):
    script = ROOT / "data/protocol/make_golden_vectors.py"
    copy = tmp_path / "make_golden_vectors.py"
    copy.write_text(script.read_text())
    subprocess.run([sys.executable, str(copy)], check=True, cwd=ROOT, capture_output=True)
    assert json.loads((tmp_path / "golden_vectors.json").read_text()) == GOLDEN


def test_crc_matches_binascii_and_the_check_value():
    assert P.crc16(b"123456789") == 0x29B1 == int(GOLDEN["crc"]["check"], 16)
    for v in GOLDEN["frames"]:
        raw = bytes.fromhex(v["bytes_hex"])
        body = raw[1:raw.index(b"*")]
        assert int(raw[-5:-1], 16) == binascii.crc_hqx(body, 0xFFFF), v["name"]


def test_figure15_sample_encodes_to_the_papers_digits():
    pk = P.MovePacket(2070, 900, 250, 255, P.MODE_DISCRETE, ("forward", "turn_left"))
    assert pk.encode() == "20700900250255112"
    # The paper prints 16 digits; ours is that with the PWM's second 5 restored.
    printed = "2 0 7 0 0 9 0 0 2 5 0 2 5 1 1 2".replace(" ", "")
    assert pk.encode().replace("255", "25", 1) == printed
    assert P.MovePacket.decode(pk.encode()) == pk


@pytest.mark.parametrize("v", GOLDEN["packets"], ids=lambda v: v["name"])
def test_packets(v):
    pk = P.MovePacket(**{**v["fields"], "moves": tuple(v["fields"]["moves"])})
    assert pk.encode() == v["digits"]
    assert P.MovePacket.decode(v["digits"]) == pk


@pytest.mark.parametrize("v", GOLDEN["frames"], ids=lambda v: v["name"])
def test_frames_encode_and_decode(v):
    f = P.Frame(v["robot_id"], v["seq"], v["type"], v["payload"], v["echo"])
    assert f.encode() == bytes.fromhex(v["bytes_hex"]) == v["text"].encode()
    assert P.decode(bytes.fromhex(v["bytes_hex"])) == f


@pytest.mark.parametrize("v", GOLDEN["rejects"], ids=lambda v: v["name"])
def test_rejects(v):
    with pytest.raises(P.ProtocolError) as e:
        P.decode(bytes.fromhex(v["bytes_hex"]))
    assert e.value.reason == v["reason"]


def test_stream_reader_yields_only_the_whole_frames():
    by_name = {v["name"]: bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["frames"]}
    data = bytes.fromhex(GOLDEN["stream"]["bytes_hex"])
    want = [by_name[n] for n in GOLDEN["stream"]["frames"]]
    r = P.FrameReader()
    got = [ln for ln in r.feed(data)]
    ok = []
    for ln in got:
        try:
            ok.append(P.decode(ln).encode())
        except P.ProtocolError:
            pass
    assert ok == want
    # byte by byte gives the same
    r2 = P.FrameReader()
    assert [ln for b in data for ln in r2.feed(bytes([b]))] == got
    assert r.dropped >= 2          # the truncated frame and the over-long line


@pytest.mark.parametrize("v", GOLDEN["exactly_once"], ids=lambda v: f"{v['last']}-{v['seq']}")
def test_exactly_once_window(v):
    assert P.is_newer(v["seq"], v["last"]) is v["execute"]


def test_status_roundtrip_signed_counters():
    s = P.Status("M", True, 0x1234, -2070, 5, -(2 ** 31), 7)
    assert P.Status.decode(s.encode()) == s and s.moving


@pytest.mark.parametrize("kw,msg", [
    (dict(linear=10000), "linear"), (dict(pwm=-1), "pwm"), (dict(mode=3), "mode"),
    (dict(moves=()), "1 to 16"), (dict(moves=("jump",)), "unknown move"), (dict(standby_ms=1.5), "standby")])
def test_bad_packet_fields_name_the_field(kw, msg):
    base = dict(linear=1, rotation=1, standby_ms=0, pwm=255, mode=1, moves=("forward",))
    with pytest.raises(P.ProtocolError, match=msg):
        P.MovePacket(**{**base, **kw})


@pytest.mark.parametrize("v", GOLDEN["sessions"], ids=lambda v: f"{v['session']}-{v['frame_session']}-{v['seq']}")
def test_session_and_sequence_verdicts(v):
    """A command of another session is refused (N S) before the sequence is looked at: a frame sent
    before a reset never runs again; within a session the half-window rule decides."""
    assert P.verdict(v["session"], v["seq_known"], v["last"], v["frame_session"], v["seq"]) == v["verdict"]


def test_move_and_stop_carry_the_session():
    pk = P.MovePacket(2070, 900, 250, 255, 1, ("forward", "turn_left"))
    f = P.decode(P.move_frame(1, 5, 0xBEEF, pk))
    assert (f.session, f.move()) == (0xBEEF, pk) and f.payload == "BEEF20700900250255112"
    assert P.decode(P.Frame(1, 6, "S", P.stop_payload(0x0042)).encode()).session == 0x42
    st = P.Status("I", True, 5, 1, 2, 3, 4, 0xCAFE)
    assert P.Status.decode(st.encode()) == st and len(st.encode()) == P.STATUS_LEN == 38
    with pytest.raises(P.ProtocolError, match="no session"):
        _ = P.Frame(1, 1, "Q").session


def test_a_reply_echoes_the_crc_of_the_request_it_answers():
    """Version 2: a reply names its request by the request's CRC (ahead of its payload on the wire),
    so two requests of one id and sequence (two hosts, or a stale frame) get replies that differ."""
    assert GOLDEN["version"] == P.VERSION == 2
    pk = P.MovePacket(100, 0, 0, 255, 1, ("forward",))
    a = P.decode(P.move_frame(1, 7, 0, pk))
    b = P.decode(P.move_frame(1, 7, 0, P.MovePacket(101, 0, 0, 255, 1, ("forward",))))
    assert a.crc != b.crc
    ra = P.decode(P.reply_frame(1, a, "A", "E"))
    assert (ra.seq, ra.payload, ra.echo) == (7, "E", a.crc) and ra.echo != b.crc
    assert P.reply_frame(1, a, "A", "E")[8:12] == f"{a.crc:04X}".encode()
    bad = P.move_frame(1, 8, 0, pk)[:-5] + b"0000\n"                  # a CRC the body does not give
    n = P.decode(P.reply_frame(1, bad, "N", "C"))
    assert (n.seq, n.echo) == (8, 0) and P.crc_field(bad) == 0
    with pytest.raises(P.ProtocolError, match="unreadable"):
        P.reply_frame(1, b"$0100", "N", "F")
    with pytest.raises(P.ProtocolError, match="echo"):
        P.Frame(1, 1, "A", "E").encode()
    with pytest.raises(P.ProtocolError, match="no echo"):
        P.Frame(1, 1, "Q", "", 5).encode()


def test_broadcast_carries_only_the_emergency_stop_and_the_configuration():
    assert P.decode(P.estop_frame(3)) == P.Frame(0xFF, 3, "X")
    for typ, payload in (("M", "0000" "00100000000255111"), ("S", "0000"), ("Q", "")):
        with pytest.raises(P.ProtocolError, match="broadcast") as e:
            P.decode(P.Frame(P.BROADCAST, 1, typ, payload).encode())
        assert e.value.reason == "field"
    with pytest.raises(P.ProtocolError, match="broadcast"):
        P.decode(P.Frame(2, 1, "X").encode())


def test_configuration_payloads():
    prep = P.config_payload(0x48530002, 2)
    assert prep == "PHSPID4853000202" and len(prep) == P.CONFIG_PREPARE_LEN
    assert P.parse_config(prep) == P.Config("P", 0x48530002, 2, None)
    com = P.config_payload(0x48530002, 2, 0xBEEF)
    assert P.parse_config(com) == P.Config("C", 0x48530002, 2, 0xBEEF) and len(com) == P.CONFIG_COMMIT_LEN
    with pytest.raises(P.ProtocolError, match="01..FE"):
        P.parse_config(prep[:-2] + "FF")
    for bad in ("new_id", 0), ("new_id", 255), ("serial", -1):
        with pytest.raises(P.ProtocolError, match=bad[0].split("_")[-1]):
            P.config_payload(**{"serial": 1, "new_id": 2, bad[0]: bad[1]})
