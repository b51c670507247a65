"""The firmware (firmware/): the shared C protocol code against every golden vector (native build,
ctypes), and the robot image under simavr with its UART on a pty, driven by hsp_lib.robot.link unchanged;
then the SX1278 driver against the harness's register model, and the whole link through the RF
controller image (two simulated chips).

The firmware is built with ``make -C firmware BUILD=<tmp>`` once per session. Without the toolchain
(gcc-avr, avr-libc, libsimavr-dev, libelf-dev) the tests skip with the reason; with
HSP_REQUIRE_FIRMWARE=1 (set by .ci/run) they fail instead.

The harness (firmware/sim/hsp_sim.c) paces the simulated ATmega328P to wall time, feeds the UART at
57600 baud and drives the four encoder lines at ``enc_rate`` x duty/255 pulses per second from the
PWM registers; its ``s`` command reports the duty and direction of every motor, the rising edges
it raised on each encoder (total and signed by the DIR pin), resets seen and the simulated vs wall
clock. The reply model for the exact-reply tests is the Python reference: FrameReader +
SimRobot._handle (hsp_lib/robot/simrobot.py).
"""
from __future__ import annotations

import ctypes
import json
import os
import random
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import serial

from hsp_lib.robot import protocol as P
from hsp_lib.robot.airtime import lora_airtime_s
from hsp_lib.robot.fleet import Fleet, configure_id
from hsp_lib.robot.link import RobotEStopped, RobotLink, RobotNotResponding, RobotRestarted
from hsp_lib.robot.simrobot import SimParams, SimRobot

ROOT = Path(__file__).resolve().parents[1]
FW = ROOT / "firmware"
GOLDEN = json.loads((ROOT / "data/protocol/golden_vectors.json").read_text())
REQUIRED = os.environ.get("HSP_REQUIRE_FIRMWARE", "") not in ("", "0")

pytestmark = pytest.mark.firmware


def _missing(tools, headers=()):
    """Tools not on PATH, and (compiler, header) pairs that do not preprocess."""
    miss = [t for t in tools if shutil.which(t) is None]
    for cc, header in headers:
        if shutil.which(cc) is None:
            continue
        args = [cc, "-mmcu=atmega328p"] if cc == "avr-gcc" else [cc]
        r = subprocess.run([*args, "-E", "-x", "c", "-"], input=f"#include <{header}>\n", capture_output=True,
                           text=True)
        if r.returncode:
            miss.append(header)
    return miss


def _unavailable(what: str, miss):
    msg = f"{what} needs {', '.join(miss)} (Debian: apt-get install gcc-avr avr-libc simavr libsimavr-dev libelf-dev)"
    if REQUIRED:
        pytest.fail(f"HSP_REQUIRE_FIRMWARE is set but {msg}")
    pytest.skip(msg)


def _make(build: Path, *targets):
    proc = subprocess.run(["make", "-C", str(FW), f"BUILD={build}", *targets], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_missing_toolchain_skips_or_fails_as_ci_demands(monkeypatch):
    """Without the tools these tests skip with the reason; with HSP_REQUIRE_FIRMWARE=1 (.ci/run)
    they fail instead. (Runs without any toolchain.)"""
    assert _missing(["surely-not-a-tool-hsp"]) == ["surely-not-a-tool-hsp"]
    monkeypatch.setattr(sys.modules[__name__], "REQUIRED", False)
    with pytest.raises(pytest.skip.Exception, match="apt-get install gcc-avr"):
        _unavailable("the firmware build", ["avr-gcc"])
    monkeypatch.setattr(sys.modules[__name__], "REQUIRED", True)
    with pytest.raises(pytest.fail.Exception, match="HSP_REQUIRE_FIRMWARE is set"):
        _unavailable("the firmware build", ["avr-gcc"])


@pytest.fixture(scope="session")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("firmware_build")


@pytest.fixture(scope="session")
def libproto(build_dir):
    miss = _missing(["make", "cc"])
    if miss:
        _unavailable("the native protocol build", miss)
    _make(build_dir, "host")
    lib = ctypes.CDLL(str(build_dir / "libhsp_proto.so"))
    lib.hsp_crc16.restype = ctypes.c_uint16
    lib.hsp_crc16.argtypes = [ctypes.c_char_p, ctypes.c_uint16]
    lib.hsp_is_newer.restype = ctypes.c_uint8
    lib.hsp_is_newer.argtypes = [ctypes.c_uint16, ctypes.c_uint16]
    lib.hsp_verdict.restype = ctypes.c_char
    lib.hsp_verdict.argtypes = [ctypes.c_uint16, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint16]
    lib.hsp_decode.restype = ctypes.c_int
    lib.hsp_decode.argtypes = [ctypes.c_char_p, ctypes.c_uint8, ctypes.POINTER(CFrame)]
    lib.hsp_encode.restype = ctypes.c_uint8
    lib.hsp_encode.argtypes = [ctypes.c_uint8, ctypes.c_uint16, ctypes.c_char, ctypes.c_uint16, ctypes.c_char_p,
                               ctypes.c_uint8, ctypes.c_char_p]
    lib.hsp_packet_decode.restype = ctypes.c_int
    lib.hsp_packet_decode.argtypes = [ctypes.c_char_p, ctypes.c_uint8, ctypes.POINTER(CPacket)]
    lib.hsp_packet_encode.restype = ctypes.c_uint8
    lib.hsp_packet_encode.argtypes = [ctypes.POINTER(CPacket), ctypes.c_char_p]
    lib.hsp_status_decode.restype = ctypes.c_int
    lib.hsp_status_decode.argtypes = [ctypes.c_char_p, ctypes.c_uint8, ctypes.POINTER(CStatus)]
    lib.hsp_status_encode.restype = ctypes.c_uint8
    lib.hsp_status_encode.argtypes = [ctypes.POINTER(CStatus), ctypes.c_char_p]
    lib.hsp_reader_init.argtypes = [ctypes.POINTER(CReader)]
    lib.hsp_reader_feed.restype = ctypes.c_uint8
    lib.hsp_reader_feed.argtypes = [ctypes.POINTER(CReader), ctypes.c_uint8]
    return lib


@pytest.fixture(scope="session")
def firmware(build_dir):
    miss = _missing(["make", "cc", "avr-gcc", "avr-objcopy", "avr-size"],
                    [("avr-gcc", "avr/io.h"), ("cc", "simavr/sim_avr.h"), ("cc", "libelf.h")])
    if miss:
        _unavailable("the firmware build", miss)
    _make(build_dir, "avr", "sim")
    return build_dir


# ============================================================================ native build via ctypes
class CFrame(ctypes.Structure):
    _fields_ = [("id", ctypes.c_uint8), ("seq", ctypes.c_uint16), ("type", ctypes.c_char),
                ("payload_len", ctypes.c_uint8), ("payload", ctypes.c_char * 39), ("session", ctypes.c_uint16),
                ("echo", ctypes.c_uint16), ("crc", ctypes.c_uint16)]


class CPacket(ctypes.Structure):
    _fields_ = [("linear", ctypes.c_uint16), ("rotation", ctypes.c_uint16), ("standby_ms", ctypes.c_uint16),
                ("pwm", ctypes.c_uint8), ("mode", ctypes.c_uint8), ("n_moves", ctypes.c_uint8),
                ("moves", ctypes.c_uint8 * 16)]


class CStatus(ctypes.Structure):
    _fields_ = [("state", ctypes.c_char), ("seq_known", ctypes.c_uint8), ("last_seq", ctypes.c_uint16),
                ("linear", ctypes.c_int32), ("lateral", ctypes.c_int32), ("rotation", ctypes.c_int32),
                ("rejected", ctypes.c_uint16), ("session", ctypes.c_uint16)]


class CReader(ctypes.Structure):
    _fields_ = [("buf", ctypes.c_uint8 * 64), ("len", ctypes.c_uint8), ("in_frame", ctypes.c_uint8),
                ("ready", ctypes.c_uint8), ("dropped", ctypes.c_uint16)]


REASON = {0: None, 1: "crc", 2: "format", 3: "length", 4: "field"}


def c_decode(lib, line: bytes):
    f = CFrame()
    r = lib.hsp_decode(line, min(len(line), 255), ctypes.byref(f))
    if r:
        return REASON[r], None
    typ = f.type.decode()
    frame = P.Frame(f.id, f.seq, typ, f.payload[:f.payload_len].decode(), f.echo if typ in P.ROBOT_TYPES else None)
    assert f.session == (frame.session if frame.type in "MS" else 0)
    assert f.crc == frame.crc and (typ in P.ROBOT_TYPES or f.echo == 0)
    return None, frame


def c_reader_lines(lib, data: bytes):
    r = CReader()
    lib.hsp_reader_init(ctypes.byref(r))
    out = []
    for b in data:
        n = lib.hsp_reader_feed(ctypes.byref(r), b)
        if n:
            out.append(bytes(r.buf[:n]))
    return out, r.dropped


def py_decode(line: bytes):
    try:
        return None, P.decode(line)
    except P.ProtocolError as e:
        return e.reason, None


def test_c_crc_check_value_and_golden_crcs(libproto):
    assert libproto.hsp_crc16(b"123456789", 9) == 0x29B1 == int(GOLDEN["crc"]["check"], 16)
    for v in GOLDEN["frames"]:
        raw = bytes.fromhex(v["bytes_hex"])
        body = raw[1:raw.index(b"*")]
        assert libproto.hsp_crc16(body, len(body)) == int(raw[-5:-1], 16), v["name"]


@pytest.mark.parametrize("v", GOLDEN["packets"], ids=lambda v: v["name"])
def test_c_packets(libproto, v):
    pk = CPacket()
    d = v["digits"].encode()
    assert libproto.hsp_packet_decode(d, len(d), ctypes.byref(pk)) == 0
    f = v["fields"]
    assert (pk.linear, pk.rotation, pk.standby_ms, pk.pwm, pk.mode) == (
        f["linear"], f["rotation"], f["standby_ms"], f["pwm"], f["mode"])
    assert [pk.moves[i] for i in range(pk.n_moves)] == [P.MOVE_CODES[m] for m in f["moves"]]
    out = ctypes.create_string_buffer(40)
    n = libproto.hsp_packet_encode(ctypes.byref(pk), out)
    assert out.raw[:n] == d


@pytest.mark.parametrize("v", GOLDEN["frames"], ids=lambda v: v["name"])
def test_c_frames_decode_and_encode(libproto, v):
    raw = bytes.fromhex(v["bytes_hex"])
    reason, f = c_decode(libproto, raw)
    assert reason is None
    assert f == P.Frame(v["robot_id"], v["seq"], v["type"], v["payload"], v["echo"])
    assert c_decode(libproto, raw[:-1]) == (None, f)            # without the newline too
    out = ctypes.create_string_buffer(64)
    pl = v["payload"].encode()
    n = libproto.hsp_encode(v["robot_id"], v["seq"], v["type"].encode(), v["echo"] or 0, pl, len(pl), out)
    assert out.raw[:n] == raw
    if v["type"] == "R":                                          # status fields, both ways
        st = CStatus()
        assert libproto.hsp_status_decode(pl, len(pl), ctypes.byref(st)) == 0
        want = P.Status.decode(v["payload"])
        assert (st.state.decode(), bool(st.seq_known), st.last_seq, st.linear, st.lateral, st.rotation,
                st.rejected, st.session) == (want.state, want.seq_known, want.last_seq, want.linear, want.lateral,
                                             want.rotation, want.rejected, want.session)
        buf = ctypes.create_string_buffer(40)
        assert libproto.hsp_status_encode(ctypes.byref(st), buf) == 38 and buf.raw[:38] == pl


@pytest.mark.parametrize("v", GOLDEN["rejects"], ids=lambda v: v["name"])
def test_c_rejects(libproto, v):
    assert c_decode(libproto, bytes.fromhex(v["bytes_hex"]))[0] == v["reason"]


def test_c_stream_reader_matches_python(libproto):
    data = bytes.fromhex(GOLDEN["stream"]["bytes_hex"])
    by_name = {v["name"]: bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["frames"]}
    lines, dropped = c_reader_lines(libproto, data)
    r = P.FrameReader()
    assert lines == r.feed(data) and dropped == r.dropped >= 2
    good = [ln for ln in lines if c_decode(libproto, ln)[0] is None]
    assert good == [by_name[n] for n in GOLDEN["stream"]["frames"]]


@pytest.mark.parametrize("v", GOLDEN["exactly_once"], ids=lambda v: f"{v['last']}-{v['seq']}")
def test_c_exactly_once_window(libproto, v):
    assert bool(libproto.hsp_is_newer(v["seq"], v["last"])) is v["execute"]


@pytest.mark.parametrize("v", GOLDEN["sessions"], ids=lambda v: f"{v['session']}-{v['frame_session']}-{v['seq']}")
def test_c_session_verdicts(libproto, v):
    got = libproto.hsp_verdict(v["session"], v["seq_known"], v["last"], v["frame_session"], v["seq"]).decode()
    assert got == v["verdict"]


def test_c_decoder_agrees_with_python_on_mutated_frames(libproto):
    """4000 golden frames with bytes flipped, dropped, inserted or cut: C and Python give the same
    verdict (reason) and, when accepted, the same frame; the readers split the same lines."""
    rng = random.Random(6)
    frames = [bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["frames"]]
    frames += [bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["rejects"]]
    alphabet = b"0123456789ABCDEFabcdef$*\nMSQANRIWx \x00\x7f\xff"
    verdicts = {}
    stream = bytearray()
    for _ in range(4000):
        b = bytearray(rng.choice(frames))
        for _ in range(rng.randint(1, 3)):
            op, i = rng.randrange(4), rng.randrange(len(b))
            if op == 0:
                b[i] = rng.choice(alphabet)
            elif op == 1 and len(b) > 1:
                del b[i]
            elif op == 2:
                b.insert(i, rng.choice(alphabet))
            else:
                b = b[:i + 1]
        line = bytes(b)
        got, want = c_decode(libproto, line), py_decode(line)
        assert got == want, line
        verdicts[want[0]] = verdicts.get(want[0], 0) + 1
        stream += line
    assert set(verdicts) >= {None, "crc", "format", "field"}          # every path was exercised
    lines, dropped = c_reader_lines(libproto, bytes(stream))
    r = P.FrameReader()
    assert lines == r.feed(bytes(stream)) and dropped == r.dropped


# ============================================================================ simavr
class Sim:
    """firmware/build/hsp_sim running an image; ``port`` is its pty. Ended by its pid."""

    def __init__(self, build: Path, *args, elf="robot.elf", log: Path | None = None):
        self.log = open(log or os.devnull, "w")
        self.proc = subprocess.Popen([str(build / "hsp_sim"), *args, str(build / elf)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True, bufsize=1)
        self.info = json.loads(self._line(10))
        self.port = self.info["port"]

    def _line(self, timeout):
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if r else ""
        if not line:
            raise RuntimeError(f"hsp_sim gave no answer within {timeout} s (rc {self.proc.poll()})")
        return line

    def cmd(self, c: str) -> dict:
        self.proc.stdin.write(c + "\n")
        self.proc.stdin.flush()
        return json.loads(self._line(5))

    def state(self) -> dict:
        return self.cmd("s")

    def wait(self, cond, timeout_s=5.0, poll_s=0.01):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            s = self.state()
            if cond(s):
                return s
            time.sleep(poll_s)
        raise AssertionError(f"harness condition not met within {timeout_s} s: {s}")

    def close(self):
        if self.proc.poll() is None:
            try:
                self.cmd("q")
                self.proc.wait(5)
            except Exception:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        for s in (self.proc.stdin, self.proc.stdout):
            s.close()
        self.log.close()


@pytest.fixture
def sim_factory(firmware, tmp_path):
    sims = []

    def make(*args, elf="robot.elf"):
        s = Sim(firmware, *args, elf=elf, log=tmp_path / f"hsp_sim_{len(sims)}.log")
        sims.append(s)
        return s
    make.build = firmware
    yield make
    for s in sims:
        s.close()


class Model:
    """The Python reference behind a byte stream: FrameReader + SimRobot._handle (no motion clock)."""

    def __init__(self, session: int = 0):
        self.robot = SimRobot(SimParams(session=session))     # a chip's first boot: session 0
        self.reader = P.FrameReader()

    def settle(self):
        """Let the model's moves run to their end (the firmware's finished meanwhile)."""
        t = 1e6
        while self.robot.state == "M" and t < 1e8:
            self.robot._advance(t)          # each call ends one planned move
            t += 1e6

    def feed(self, data: bytes) -> list[bytes]:
        out = []
        for line in self.reader.feed(data):
            r = self.robot._handle(line, 0.0)
            if r is not None:
                out.append(r)
        return out


def open_raw(port):
    return serial.serial_for_url(port, baudrate=57600, timeout=0.02, exclusive=True)


def exchange(ser, data: bytes, n_expected: int, quiet_s=0.12, timeout_s=2.0) -> list[bytes]:
    """Write data; collect reply lines until n_expected arrived (then quiet_s more) or timeout_s."""
    ser.write(data)
    ser.flush()
    reader, got = P.FrameReader(), []
    t_end = time.monotonic() + timeout_s
    t_quiet = None
    while time.monotonic() < (t_quiet or t_end):
        got += reader.feed(ser.read(ser.in_waiting or 1))
        if len(got) >= n_expected and t_quiet is None:
            t_quiet = time.monotonic() + quiet_s
    return got


def status_fields(line: bytes):
    f = P.decode(line)
    s = f.status()
    return f.seq, s.state, s.seq_known, s.last_seq, s.rejected, s.session


def assert_same_replies(got: list[bytes], want: list[bytes]):
    """A/N replies byte for byte; R replies by sequence, state, last sequence and rejected count
    (the model's odometry is commanded counts, the firmware's what the encoders counted)."""
    assert len(got) == len(want), (got, want)
    for g, w in zip(got, want):
        if w[7:8] == b"R":
            assert status_fields(g) == status_fields(w), (g, w)
        else:
            assert g == w


def test_link_talks_to_the_firmware(sim_factory):
    sim = sim_factory()
    with RobotLink(sim.port, robot_id=1) as link:                      # default 0.25 s reply timeout
        st = link.sync()
        assert st == P.Status("I", False, 0, 0, 0, 0, 0)
        t0 = time.monotonic()
        ack = link.move(["forward", "turn_left"], linear=207, rotation=90, standby_ms=100, pwm=255)
        assert (ack.type, ack.payload, ack.seq) == ("A", "E", 3)      # after the two status queries
        st = link.wait_idle(poll_s=0.05)
        took = time.monotonic() - t0
        assert (st.state, st.seq_known, st.last_seq) == ("I", True, 3)
        assert (st.linear, st.lateral, st.rotation, st.rejected) == (207, 0, -90, 0)
        stats = link.stats
    s = sim.state()
    assert s["rises"] == [297] * 4 and s["signed"] == [117, 297, 117, 297]
    assert stats.timeouts == 0 and stats.retries == 0 and stats.bad_replies == 0
    # 297 pulses at 2000/s plus two standbys of 100 ms: about 0.35 s of simulated (= wall) time
    assert 0.3 < took < 2.0
    assert 0.2 < s["speed"] <= 1.05 and s["resets"] == 0        # paced to wall time, never ahead of it


def test_golden_frames_over_the_uart_give_the_reference_replies(sim_factory):
    """Every golden host frame and reject vector, then the golden stream, fed to the firmware's
    UART; the replies equal the Python reference's (SimRobot) for the same bytes."""
    sim = sim_factory("--enc-rate", "400")                    # the 2070-count move outlasts the exchange
    frames = {v["name"]: bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["frames"]}
    model = Model()
    with open_raw(sim.port) as ser:
        steps = [frames["query"], frames["move_strafe"]]                  # status after reset; a foreign id
        steps += [bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["rejects"]]
        steps += [frames["query"], frames["move_figure15"], frames["move_figure15"],
                  P.Frame(1, 3, "M", "0000" "00100010000255111").encode(),     # busy
                  P.Frame(1, 4, "M", "0001" "00100010000255111").encode(),     # another session
                  frames["stop"], frames["query"], bytes.fromhex(GOLDEN["stream"]["bytes_hex"])]
        n_replies = {}
        for data in steps:
            want = model.feed(data)
            got = exchange(ser, data, len(want))
            assert_same_replies(got, want)
            for w in want:
                k = P.decode(w).type + P.decode(w).payload[:1]
                n_replies[k] = n_replies.get(k, 0) + 1
        # every reply kind was seen: status, executed, duplicate, busy, wrong session, bad CRC, bad format
        kinds = ("RI", "AE", "AD", "NB", "NS", "NC", "NF")
        assert {k: n_replies.get(k, 0) > 0 for k in kinds} == dict.fromkeys(kinds, True)
        st = P.decode(exchange(ser, P.Frame(1, 9, "Q").encode(), 1)[0]).status()
    assert (st.state, st.last_seq, st.rejected) == ("I", 2, model.robot.rejected)
    assert model.robot.rejected >= len(GOLDEN["rejects"]) - 2         # no_start and too_long never reach decode
    # the stop cut the move short: the odometry is what the encoders counted, not the command
    s = sim.state()
    assert 0 < st.linear < 2070 and st.linear == sum(s["signed"]) // 4 and s["resets"] == 0


MOVES = [  # name, counts, expected sign per wheel (FL FR RL RR), odometry axis and sign
    ("forward", 150, (1, 1, 1, 1), (1, 0, 0)),
    ("backward", 120, (-1, -1, -1, -1), (-1, 0, 0)),
    ("turn_left", 90, (-1, 1, -1, 1), (0, 0, -1)),
    ("turn_right", 60, (1, -1, 1, -1), (0, 0, 1)),
    ("strafe_left", 75, (-1, 1, 1, -1), (0, -1, 0)),
    ("strafe_right", 45, (1, -1, -1, 1), (0, 1, 0)),
]


def test_each_move_stops_at_its_commanded_count(sim_factory):
    sim = sim_factory()
    with RobotLink(sim.port) as link:
        link.sync()
        odo = [0, 0, 0]
        for name, n, signs, axis in MOVES:
            before = sim.state()
            lin, rot = (0, n) if name.startswith("turn") else (n, 0)
            assert link.move([name], linear=lin, rotation=rot, standby_ms=0, pwm=255).payload == "E"
            st = link.wait_idle(poll_s=0.02)
            after = sim.state()
            rises = [a - b for a, b in zip(after["rises"], before["rises"])]
            signed = [a - b for a, b in zip(after["signed"], before["signed"])]
            assert rises == [n] * 4, name
            assert signed == [s * n for s in signs], name
            assert after["duty"] == [0, 0, 0, 0], name
            odo = [o + a * n for o, a in zip(odo, axis)]
            assert [st.linear, st.lateral, st.rotation] == odo, name
        # a whole packet: all six moves and a stop code, continuous mode, 33 counts each
        before = sim.state()
        link.move(["forward", "turn_right", "strafe_right", "backward", "stop", "turn_left", "strafe_left"],
                  linear=33, rotation=33, standby_ms=0, pwm=255, mode=0)
        st = link.wait_idle(poll_s=0.02)
        after = sim.state()
        assert [a - b for a, b in zip(after["rises"], before["rises"])] == [6 * 33] * 4
        assert [a - b for a, b in zip(after["signed"], before["signed"])] == [0, 0, 0, 0]
        assert [st.linear, st.lateral, st.rotation] == odo and st.rejected == 0


def test_pwm_duty_and_discrete_standby(sim_factory):
    sim = sim_factory()

    def pulse_rate(link, **move):
        """Duty and direction seen while driving, and the encoder pulse rate (per simulated second)."""
        link.move(**move)
        s0 = sim.state()
        s1 = sim.wait(lambda s: s["duty"] == [0] * 4, poll_s=0.002)
        link.wait_idle(poll_s=0.02)
        rate = (s1["rises"][0] - s0["rises"][0] - 1) / (s1["t_rise"][0] - s0["t_rise"][0])
        return s0, rate

    with RobotLink(sim.port) as link:
        link.sync()
        s0, r_half = pulse_rate(link, moves=["forward"], linear=500, pwm=128, standby_ms=0)
        assert s0["duty"] == [128] * 4 and s0["dir"] == [1] * 4
        s0, r_full = pulse_rate(link, moves=["backward"], linear=500, pwm=255, standby_ms=0)
        assert s0["duty"] == [255] * 4 and s0["dir"] == [-1] * 4
        # the harness's encoders follow the PWM the firmware set: 2000 x duty/255 pulses per second
        assert r_full == pytest.approx(2000, rel=0.05) and r_half == pytest.approx(2000 * 128 / 255, rel=0.05)
        s0, _ = pulse_rate(link, moves=["forward"], linear=10, pwm=5, standby_ms=0)
        assert s0["duty"] == [30] * 4                                  # below the N20's stall duty
        # discrete mode: standby after each move; two stop moves of 300 ms each keep it 'M' for 0.6 s
        t0 = sim.state()["sim_s"]
        link.move(["stop", "stop"], standby_ms=300, mode=1)
        st = link.wait_idle(poll_s=0.02)
        dt = sim.state()["sim_s"] - t0
        assert st.state == "I" and 0.6 <= dt < 1.0, dt
        t0 = sim.state()["sim_s"]
        link.move(["stop", "stop"], standby_ms=300, mode=0)           # continuous: no standby
        st = link.wait_idle(poll_s=0.02)
        assert st.state == "I" and sim.state()["sim_s"] - t0 < 0.3


def test_injected_encoder_pulses_stop_each_motor_at_its_count(sim_factory):
    sim = sim_factory("--no-auto")                 # the encoders pulse only when told
    with RobotLink(sim.port) as link:
        link.sync()
        link.move(["strafe_left"], linear=40, standby_ms=0)
        assert sim.state()["duty"] == [255] * 4
        for m in range(4):
            sim.cmd(f"pulse {m} 39")
        sim.wait(lambda s: s["pending"] == 0)
        st = link.status()
        assert st.state == "M" and sim.state()["duty"] == [255] * 4      # one short: still driving
        for m in range(4):
            sim.cmd(f"pulse {m} 1")
            s = sim.wait(lambda s, m=m: s["pending"] == 0 and s["duty"][m] == 0)
            assert s["duty"] == [0] * (m + 1) + [255] * (3 - m), m        # that motor, and only it, stops
            assert link.status().state == ("I" if m == 3 else "M")
        st = link.status()
        assert (st.linear, st.lateral, st.rotation) == (0, -40, 0)
        sim.cmd("pulse 0 5")                                           # pulses while idle count nothing
        sim.wait(lambda s: s["pending"] == 0)
        assert link.status().lateral == -40


def test_garbage_and_truncated_frames_are_rejected_without_a_reset(sim_factory):
    sim = sim_factory()
    model = Model()
    rng = random.Random(42)
    good = P.Frame(1, 0x0100, "M", "0000" "00200000000255111").encode()
    with open_raw(sim.port) as ser:
        for data in (P.Frame(1, 0xFFF0, "Q").encode(), good):
            assert_same_replies(exchange(ser, data, len(want := model.feed(data))), want)
        time.sleep(0.1)                    # two moves of 20 counts: 20 ms at 2000 pulses/s
        model.settle()
        chunks = [bytes(rng.randrange(256) for _ in range(120)).replace(b"$", b"#"),      # noise, no frame
                  bytes(rng.randrange(256) for _ in range(120)),                          # noise with '$'
                  good[:12] + b"\n", good[:20] + b"\n",                        # truncated: no CRC field to echo, no N
                  good[:15] + P.Frame(1, 0xFFF1, "Q").encode(),                            # truncated by a new '$'
                  b"$" + b"A" * 90 + b"\n",                                                # over-long
                  good[:-5] + b"0000\n",                                                   # CRC wrong, NACK C
                  good.replace(b"M", b"M\x07"),                                            # control byte
                  P.Frame(1, 0x0101, "A", "E", 0).encode(),                                # a robot's frame
                  P.Frame(2, 0x0101, "M", "0000" "00200000000255111").encode()[:-3] + b"00\n"]   # foreign, bad CRC
        for data in chunks:
            want = model.feed(data)
            assert_same_replies(exchange(ser, data, len(want), quiet_s=0.08), want)
        st = P.decode(exchange(ser, P.Frame(1, 0xFFF2, "Q").encode(), 1)[0]).status()
        assert st.seq_known and st.last_seq == 0x0100 and st.state == "I"
        assert st.rejected == model.robot.rejected >= 6 and st.linear == 40
        assert sim.state()["resets"] == 0
    # and the link carries on after the sequence it reads back
    with RobotLink(sim.port) as link:
        assert link.sync().last_seq == 0x0100
        assert link.move(["forward"], linear=5, standby_ms=0).seq == 0x0101
        assert link.wait_idle(poll_s=0.02).linear == 45


def test_watchdog_stops_the_motors(sim_factory):
    sim = sim_factory("--no-auto")                 # the motors never reach their count
    with RobotLink(sim.port) as link:
        link.sync()
        link.move(["forward"], linear=500, standby_ms=0)
        for _ in range(15):                        # 1.5 s of polls feed the watchdog
            time.sleep(0.1)
            assert link.status().state == "M"
        assert sim.state()["duty"] == [255] * 4
        t_last = sim.state()["sim_s"]
        link.status()                              # the last valid frame
        s = sim.wait(lambda s: s["duty"] == [0] * 4, timeout_s=3.0, poll_s=0.005)
        fired_after = s["sim_s"] - t_last
        assert 0.95 < fired_after < 1.3, fired_after       # WATCHDOG_MS = 1000
        st = link.status()
        assert st.state == "W" and st.last_seq == 3 and st.linear == 0
        assert link.move(["turn_left"], rotation=5, standby_ms=0).payload == "E"     # a new move is accepted
        assert link.status().state == "M" and sim.state()["duty"] == [255] * 4
        assert link.stop().payload == "E"                                            # stop always accepted
        assert link.status().state == "I" and sim.state()["duty"] == [0] * 4
        assert sim.state()["resets"] == 0


def test_images_fit_the_atmega328p(firmware):
    for elf in ("robot.elf", "rfctl.elf"):
        out = subprocess.run(["avr-size", "-A", str(firmware / elf)], capture_output=True, text=True).stdout
        sec = {ln.split()[0]: int(ln.split()[1]) for ln in out.splitlines() if ln.startswith(".")}
        assert sec[".text"] + sec.get(".data", 0) <= 32768 - 512, elf          # flash, room for a bootloader
        assert sec.get(".data", 0) + sec.get(".bss", 0) <= 2048 - 512, elf     # RAM, 512 bytes of stack
        hexfile = (firmware / elf).with_suffix(".hex")
        assert hexfile.read_text().startswith(":") and ".mmcu" not in hexfile.read_text()


def test_rf_controller_uart_path_without_radio(sim_factory):
    """Under simavr no SX1278 answers: the controller says so on its USB serial, and drops frames
    with a diagnostic line (the host's frame reader skips '#' lines) instead of hanging."""
    sim = sim_factory(elf="rfctl.elf")
    with open_raw(sim.port) as ser:
        ser.write(P.Frame(1, 1, "Q").encode())
        ser.flush()
        buf, t_end = b"", time.monotonic() + 2
        while b"frame dropped\n" not in buf and time.monotonic() < t_end:
            buf += ser.read(ser.in_waiting or 1)
    assert b"# no radio: frame dropped\n" in buf and b"$" not in buf
    assert sim.state()["resets"] == 0


# ============================================================================ radio (SX1278 register model)
def radio(sim) -> dict:
    return sim.cmd("radio")["chips"]


def test_sx1278_driver_sets_the_datasheet_registers_and_the_robot_answers_over_radio(sim_factory):
    """hsp_sim --radio puts a register-level SX1278 model (datasheet LoRa map) on the robot's SPI:
    the driver leaves it in LoRa RX continuous at 433 MHz with the documented modem settings; a
    frame delivered as a LoRa packet is answered by a LoRa packet (the reference's reply), after
    which the radio listens again; nothing goes out on the UART."""
    sim = sim_factory("--radio")
    time.sleep(0.05)                                      # boot: reset pulse, 6 ms, configuration
    r = radio(sim)["robot"]
    assert r["opmode"] == 0x8D                            # LoRa | low-frequency band | RX continuous
    assert r["frf"] == 0x6C4000 == 433_000_000 * 2 ** 19 // 32_000_000     # Frf = f * 2^19 / F_XOSC
    assert (r["mc1"], r["mc2"], r["mc3"], r["sync"], r["pa"], r["preamble"], r["dio_map1"]) == (
        0x82, 0x74, 0x04, 0x12, 0x8F, 8, 0x00)            # BW 250k CR 4/5 explicit; SF7 CRC on; AGC
    assert r["airtime_31"] == pytest.approx(lora_airtime_s(31), abs=1e-6) == pytest.approx(0.036, abs=1e-3)
    model = Model()
    frames = {v["name"]: bytes.fromhex(v["bytes_hex"]) for v in GOLDEN["frames"]}
    bad = frames["move_figure15"].replace(b"2070", b"2071")           # the crc_flipped_digit reject
    uart_out0 = sim.state()["uart_out"]
    for data in (frames["query"], frames["move_figure15"], bad, frames["stop"], frames["query"]):
        want = model.feed(data)
        sim.cmd("rx " + data.hex())
        got, t_end = [], time.monotonic() + 2
        while time.monotonic() < t_end:
            r = radio(sim)["robot"]                       # `sent` lists the packets since the last call
            got += [bytes.fromhex(h) for h in r["sent"]]
            if len(got) >= len(want) and r["opmode"] == 0x8D:
                break
            time.sleep(0.01)
        assert_same_replies(got, want)
        assert r["opmode"] == 0x8D and r["dio_map1"] == 0x00                # listening again
    assert r["tx"] == 5 and r["rx"] == 5 and r["rx_missed"] == 0
    assert sim.state()["uart_out"] == uart_out0 and sim.state()["resets"] == 0


def test_the_whole_link_through_the_rf_controller(sim_factory):
    """Two chips: RobotLink -> pty -> RF controller UART -> LoRa packet -> robot -> reply -> RF
    controller -> host, with the link's default 0.25 s reply timeout and no retry needed."""
    sim = sim_factory("--rfctl", str(sim_factory.build / "rfctl.elf"))
    assert sim.info["chips"] == 2 and sim.info["uart"] == "rfctl"
    with RobotLink(sim.port) as link:
        assert link.sync() == P.Status("I", False, 0, 0, 0, 0, 0)
        rtt = []
        for _ in range(5):
            t = time.monotonic()
            link.status()
            rtt.append(time.monotonic() - t)
        ack = link.move(["forward", "turn_right"], linear=120, rotation=60, standby_ms=50)
        assert ack.payload == "E"
        st = link.wait_idle(poll_s=0.05)
        assert (st.linear, st.lateral, st.rotation, st.last_seq) == (120, 0, 60, ack.seq)
        stats = link.stats
    s = sim.state()
    assert s["rises"] == [180] * 4 and s["signed"] == [180, 60, 180, 60]
    assert stats.retries == 0 and stats.timeouts == 0 and stats.bad_replies == 0
    # a status round trip: 14 + 56 bytes on the UART and on air (SF7, BW 250 kHz): about 0.11 s
    assert 0.08 < sorted(rtt)[2] < 0.2, rtt
    r = radio(sim)
    assert r["rfctl"]["tx"] == r["robot"]["rx"] == stats.frames_sent and r["robot"]["tx"] == r["rfctl"]["rx"]
    assert s["resets"] == 0 and s["rfctl_resets"] == 0
    # the controller forwards frame lines only: noise without '$' never goes on air
    with open_raw(sim.port) as ser:
        ser.write(b"noise without a frame start\n" * 3)
        ser.flush()
        time.sleep(0.2)
    assert radio(sim)["rfctl"]["tx"] == r["rfctl"]["tx"]


# ============================================================================ hostile traffic, resets
def _write_all(ser, data: bytes, chunk=512):
    """Write everything (the harness's back-pressure may block the writer for a while)."""
    for i in range(0, len(data), chunk):
        ser.write(data[i:i + chunk])
    ser.flush()


def _flood_stream(n_blocks: int, seq0: int, rng: random.Random) -> bytes:
    """Blocks of 160 bytes of hostile traffic around one valid query each: noise, a foreign robot's
    move, a bad-CRC frame with our id (answered N C, its CRC field echoed), a truncated one (no CRC
    field to echo: not answered), an over-long line. The replies need under half of the line's
    capacity, so every one of them can be sent."""
    good = P.Frame(1, 0x0100, "Q").encode()
    out = bytearray()
    for k in range(n_blocks):
        noise = bytes(rng.choice(b"0123456789ABCDEF*\nxyz \x00\xff") for _ in range(33))
        foreign = P.Frame(2, k, "M", "0000" "00200000000255111").encode()
        q = P.Frame(1, seq0 + k, "Q").encode()
        bad_crc = q[:-2] + (b"1" if q[-2:-1] == b"0" else b"0") + b"\n"          # answered N C
        block = (noise + foreign + P.Frame(1, seq0 + k, "Q").encode() + bad_crc + good[:9] + b"\n"
                 + b"$" + b"7" * 70 + b"\n")
        out += block + b"#" * (160 - len(block))
    return bytes(out)


def test_a_flood_at_full_baud_never_resets_the_chip_and_every_valid_query_is_answered(sim_factory):
    """4 simulated seconds of hostile traffic at 57600 baud (5.76 kB/s: the harness feeds the line's
    real rate and queues, never drops, what the chip has not taken yet): zero resets, and the replies
    equal the Python reference's byte for byte (every valid query answered, every readable bad frame
    of ours NACKed); then 1.5 s of back-to-back queries, whose replies need 3.4 times the line: the
    chip answers at the line's rate, drops what its receive ring cannot hold, and never resets."""
    sim = sim_factory()
    model = Model()
    stream = _flood_stream(144, 0x2000, random.Random(3))                    # 23040 bytes: 4.0 s of line
    want = model.feed(stream)
    with open_raw(sim.port) as ser:
        got, reader, queued = [], P.FrameReader(), []
        writer = threading.Thread(target=_write_all, args=(ser, stream))
        s0 = sim.state()
        writer.start()
        t_end, t_poll = time.monotonic() + 60, 0.0
        while len(got) < len(want) and time.monotonic() < t_end:
            got += reader.feed(ser.read(ser.in_waiting or 1))
            if time.monotonic() > t_poll:
                queued.append(sim.state()["rx_queued"])                    # bytes waiting for the line
                t_poll = time.monotonic() + 0.2
        writer.join()
        s1 = sim.state()
        assert_same_replies(got, want)
        assert sum(P.decode(w).type == "R" for w in want) == 144 and len(want) == 2 * 144
        rate = (s1["uart_in"] - s0["uart_in"]) / (s1["sim_s"] - s0["sim_s"])
        assert len(queued) > 10 and min(queued[1:-2]) > 0, queued           # the line never ran dry ...
        assert 5600 < rate <= 5761, rate                                     # ... and ran at 57600 baud
        assert s1["rxq_max"] == 8191 and s1["rxq_full"] > 0                  # the queue filled: back-pressure
        assert s1["resets"] == 0 and s1["rx_off_lost"] == 0
        # back-to-back queries: more replies asked for than the line can carry
        queries = b"".join(P.Frame(1, 0x4000 + i, "Q").encode() for i in range(620))   # 8680 bytes: 1.5 s
        writer = threading.Thread(target=_write_all, args=(ser, queries))
        writer.start()
        lines, t_end, t_poll = [], time.monotonic() + 30, 0.0
        while time.monotonic() < t_end:
            lines += reader.feed(ser.read(ser.in_waiting or 1))
            if time.monotonic() > t_poll:
                s = sim.state()
                if s["uart_in"] - s1["uart_in"] >= len(queries) and s["rx_queued"] == 0:
                    break
                t_poll = time.monotonic() + 0.1
        writer.join()
        lines += exchange(ser, b"", 0, quiet_s=0.1)
        answered = [f for f in map(P.decode, lines) if f.type == "R"]      # the chip's replies are all whole
        line_capacity = (sim.state()["sim_s"] - s["sim_s"] + 1.5) * 5760 / len(answered[0].encode())
        assert 0.8 * line_capacity < len(answered) < 620, (len(answered), line_capacity)   # it kept answering
        assert sim.state()["resets"] == 0
    with RobotLink(sim.port) as link:                                        # and serves a host after it
        link.sync()
        assert link.move(["forward"], linear=20, standby_ms=0).payload == "E"
        assert link.wait_idle(poll_s=0.02).linear == 20


def test_garbage_does_not_feed_the_motion_watchdog(sim_factory):
    """A stream of frames that are not valid commands of ours (noise, bad CRCs, other robots) keeps
    the line busy but is not a host: the motion watchdog stops a running move after 1 s all the same."""
    sim = sim_factory("--no-auto")
    with RobotLink(sim.port) as link:
        link.sync()
        link.move(["forward"], linear=500, standby_ms=0)
        t_last = sim.state()["sim_s"]
        _write_all(link.port, _flood_stream(60, 0x3000, random.Random(4)).replace(b"$01", b"$05"))
        s = sim.wait(lambda s: s["duty"] == [0] * 4, timeout_s=10, poll_s=0.01)
        assert 0.95 < s["sim_s"] - t_last < 1.3
        sim.wait(lambda s: s["rx_queued"] == 0, timeout_s=20)
        link.reader = P.FrameReader()
        link.port.reset_input_buffer()
        assert link.status().state == "W" and sim.state()["resets"] == 0


def test_after_a_reset_the_chip_boots_answers_and_refuses_a_replayed_move(sim_factory):
    """The harness's `reset` command resets the chip mid-move: it boots into a new session (the
    EEPROM boot counter; motors off, state idle, sequence unknown), answers, refuses the move frame
    captured before the reset (N S, nothing moves), and its encoders still count a new move. The
    link, told "wrong session", re-reads the status and raises RobotRestarted instead of re-sending."""
    sim = sim_factory()
    with RobotLink(sim.port) as link:
        assert link.session == 0                                         # an erased EEPROM's first boot
        ack = link.move(["forward"], linear=3000, standby_ms=0)
        captured = P.move_frame(1, ack.seq, 0, P.MovePacket(3000, 0, 0, 255, 1, ("forward",)))
        assert sim.state()["duty"] == [255] * 4
        assert sim.cmd("reset")["resets"] == 1
        sim.wait(lambda s: s["duty"] == [0] * 4)
        time.sleep(0.05)                                                 # the boot (EEPROM write: 7 ms)
        with pytest.raises(RobotRestarted, match="session 0000 -> 0001"):
            link.move(["forward"], linear=50, standby_ms=0)
        assert link.session == 1 and sim.state()["duty"] == [0] * 4
        st = link.status()
        assert (st.state, st.seq_known, st.linear, st.session) == ("I", False, 0, 1)
        reply = P.decode(exchange(link.port, captured, 1)[0])            # the replay, byte for byte
        assert (reply.type, reply.payload, reply.seq) == ("N", "S", ack.seq)
        time.sleep(0.05)
        assert sim.state()["duty"] == [0] * 4 and link.status().state == "I"
        rises0 = sim.state()["rises"]
        assert link.move(["turn_right"], rotation=30, standby_ms=0).payload == "E"
        st = link.wait_idle(poll_s=0.02)
        assert st.rotation == 30 and st.session == 1
        assert [a - b for a, b in zip(sim.state()["rises"], rises0)] == [30] * 4
        assert sim.state()["resets"] == 1


def test_a_second_host_stops_a_move_the_first_one_left_running(sim_factory):
    """Host A starts a long move and goes away without stopping (its process died); host B opens the
    port, reads the status (session, A's last sequence) and stops it: the motors are off and the
    robot idle, by the robot's own status, not by an acknowledgement."""
    sim = sim_factory()
    a = RobotLink(sim.port)
    a.move(["forward"], linear=6000, standby_ms=0)
    a.port.close()                                             # gone, no stop sent
    assert sim.state()["duty"] == [255] * 4
    with RobotLink(sim.port) as b:
        assert b.seq == a.seq and b.session == a.session
        b.stop()
        assert sim.state()["duty"] == [0] * 4 and b.status().state == "I"
    assert sim.state()["resets"] == 0


# ============================================================================ several robots, one channel
def test_emergency_stop_and_id_configuration_over_the_uart_give_the_reference_replies(sim_factory):
    """Protocol version 2 on one chip (the harness writes serial 48530001 into its EEPROM): replies
    echo their request's CRC, X stops and latches (N X to a move, unanswered), a stop releases it;
    a configuration prepare and its commit set the id (answered from the new id), which survives a
    reset (EEPROM); another serial, a commit of no prepare, a bad magic: nothing changes. The
    replies equal the Python reference's (SimRobot with that serial) byte for byte."""
    sim = sim_factory("--enc-rate", "400")
    model = Model()
    model.robot = SimRobot(SimParams(session=0, serial=0x48530001))
    mv = P.MovePacket(3000, 0, 0, 255, 1, ("forward",))

    def cfg(seq, serial, new_id, crc=None):
        return P.Frame(P.BROADCAST, seq, "C", P.config_payload(serial, new_id, crc)).encode()
    prep = cfg(0x10, 0x48530001, 5)
    steps = [P.Frame(1, 1, "Q").encode(), P.move_frame(1, 2, 0, mv), P.estop_frame(3), P.Frame(1, 4, "Q").encode(),
             P.move_frame(1, 5, 0, mv), P.move_frame(1, 2, 0, mv), P.stop_frame(1, 6, 0), P.Frame(1, 7, "Q").encode(),
             cfg(0x11, 0x48530002, 5), cfg(0x12, 0x48530001, 5, 0x1234), prep.replace(b"HSPID", b"HSPIX"), prep,
             cfg(0x13, 0x48530001, 6, P.decode(prep).crc), cfg(0x14, 0x48530001, 5, P.decode(prep).crc),
             cfg(0x14, 0x48530001, 5, P.decode(prep).crc), P.Frame(1, 8, "Q").encode(), P.Frame(5, 9, "Q").encode()]
    kinds = []
    with open_raw(sim.port) as ser:
        for data in steps:
            want = model.feed(data)
            got = exchange(ser, data, len(want), quiet_s=0.08)
            assert_same_replies(got, want)
            kinds += [(P.decode(g).robot_id, P.decode(g).type + P.decode(g).payload[:1]) for g in got]
            if data == P.estop_frame(3):
                assert sim.state()["duty"] == [0] * 4                     # stopped at once
        assert kinds == [(1, "RI"), (1, "AE"), (1, "RX"), (1, "NX"), (1, "AD"), (1, "AE"), (1, "RI"), (1, "NF"),
                         (1, "AE"), (1, "NF"), (5, "AE"), (5, "AD"), (5, "RI")]
        sim.cmd("reset")
        time.sleep(0.05)
        st = exchange(ser, P.Frame(5, 10, "Q").encode(), 1)
        assert P.decode(st[0]).robot_id == 5 and P.decode(st[0]).status().session == 1     # the id lives in EEPROM
        assert exchange(ser, P.Frame(1, 11, "Q").encode(), 0, quiet_s=0.1) == []


def _fleet_sim(sim_factory, *args):
    return sim_factory("--rfctl", str(sim_factory.build / "rfctl.elf"), "--robots", "3", *args)


def _rises(sim, i):
    return sim.cmd(f"s {i}")["rises"]


def test_three_robots_behind_one_controller_never_collide_and_a_stop_touches_one(sim_factory):
    """One controller, three robot chips (ids 1-3 in their EEPROMs) on one simulated channel: moves
    in flight to all three at once, a stop to robot 2 stops only robot 2, the emergency stop stops
    all three (confirmed robot by robot from their status: state X); the controller's polling
    keeps the channel free of collisions."""
    sim = _fleet_sim(sim_factory, "--ids", "1,2,3")
    assert sim.info["robots"] == 3 and sim.info["chips"] == 4
    with Fleet(sim.port, [1, 2, 3]) as fleet:
        acks = fleet.move_all({r: dict(moves=["forward"], linear=120 * r, standby_ms=0) for r in (1, 2, 3)})
        assert [a.payload for a in acks.values()] == ["E"] * 3
        done = fleet.wait_idle(poll_s=0.02)
        assert [done[r].linear for r in (1, 2, 3)] == [120, 240, 360]
        assert [_rises(sim, i) for i in range(3)] == [[120] * 4, [240] * 4, [360] * 4]
        fleet.move_all({r: dict(moves=["forward"], linear=6000, standby_ms=0) for r in (1, 2, 3)})
        fleet[2].stop()
        assert [sim.cmd(f"s {i}")["duty"] for i in range(3)] == [[255] * 4, [0] * 4, [255] * 4]
        assert [s.state for s in fleet.status_all().values()] == ["M", "I", "M"]
        assert fleet.emergency_stop() == {1: "X", 2: "X", 3: "X"}
        assert [sim.cmd(f"s {i}")["duty"] for i in range(3)] == [[0] * 4] * 3
        with pytest.raises(RobotEStopped):
            fleet.move(1, ["forward"], linear=10)
        fleet.release()
        stats = [link.stats for link in fleet.links.values()]
    # frames to all three written at once: the controller sends one, waits for its reply, then the next
    with open_raw(sim.port) as ser:
        burst = [P.Frame(r, 0x100 + r, "Q").encode() for r in (1, 2, 3, 1, 2, 3)]
        got = [P.decode(g) for g in exchange(ser, b"".join(burst), 6, timeout_s=3)]
    assert [(g.robot_id, g.seq, g.echo) for g in got] == [(f[0], f[1], P.decode(b).crc) for b in burst
                                                         for f in [P.parse_header(b)]]
    r = radio(sim)
    assert sim.state()["collisions"] == 0 and all(r[c]["collisions"] == 0 for c in ("robot", "robot1", "robot2", "rfctl"))
    assert sum(s.timeouts for s in stats) == 0 and sum(s.retries for s in stats) == 0
    assert all(sim.cmd(f"s {i}")["resets"] == 0 for i in range(3)) and sim.state()["rfctl_resets"] == 0


def test_unconfigured_robots_collide_until_each_is_given_its_id_by_serial(sim_factory):
    """Three robots with erased ids all answer 01: their replies to one query overlap on air and are
    all lost (the harness counts the collisions). Addressed by serial (48530001 + i), robots 2 and
    3 take their ids; then each answers alone, and keeps its id across a reset."""
    sim = _fleet_sim(sim_factory)
    link = RobotLink(sim.port, 1, sync=False, retries=2)
    with pytest.raises(RobotNotResponding, match="robot 1 did not answer Q"):
        link.status()
    assert sim.state()["collisions"] >= 3
    assert configure_id(link, 0x48530002, 2).robot_id == 2
    assert configure_id(link, 0x48530003, 3).robot_id == 3
    link.close(stop=False)
    sim.cmd("reset 1")
    time.sleep(0.05)
    c0 = sim.state()["collisions"]
    with Fleet(sim.port, [1, 2, 3]) as fleet:
        assert fleet.links[2].session == 1 and fleet.links[3].session == 0      # robot 2 rebooted, kept id 2
        assert fleet.move(3, ["turn_left"], rotation=40, standby_ms=0).payload == "E"
        assert fleet.wait_idle(poll_s=0.02)[3].rotation == -40
    assert sim.state()["collisions"] == c0 and [_rises(sim, i)[0] for i in range(3)] == [0, 0, 40]


def test_three_robots_through_loss_corruption_a_reset_and_one_switched_off(sim_factory):
    """10 % of packets lost and 5 % corrupted per receiver: every robot's moves run exactly once
    (its encoders count exactly the acknowledged moves); robot 2 reset between rounds refuses the
    move of its old session (RobotRestarted, not re-sent); robot 3 switched off fails alone,
    named, and holds the others up only by its own retries."""
    sim = _fleet_sim(sim_factory, "--ids", "1,2,3", "--p-loss", "0.1", "--p-corrupt", "0.05", "--seed", "7")
    acked = {1: 0, 2: 0, 3: 0}
    with Fleet(sim.port, [1, 2, 3], retries=8, seed=1) as fleet:
        for k in range(5):
            if k == 2:
                sim.cmd("reset 1")
                time.sleep(0.05)
            if k == 4:
                sim.cmd("off 2")
            t0 = time.monotonic()
            for r in (1, 2, 3):
                try:
                    fleet.move(r, ["forward"], linear=30, standby_ms=0)
                    acked[r] += 1
                except RobotRestarted as e:
                    assert (k, r, e.robot_id) == (2, 2, 2)
                except RobotNotResponding as e:
                    assert (k, r, e.robot_id) == (4, 3, 3) and "robot 3 did not answer" in str(e)
            fleet.wait_idle([1, 2] + ([3] if k < 4 else []), poll_s=0.02)
            assert time.monotonic() - t0 < 6.0                # robot 3 off costs its own retries, no more
        retries = sum(link.stats.retries for link in fleet.links.values())
        fleet.close()
    assert acked == {1: 5, 2: 4, 3: 4}
    assert [_rises(sim, i) for i in range(3)] == [[30 * acked[r]] * 4 for r in (1, 2, 3)]
    r = radio(sim)
    assert retries > 0 and sum(r[c]["rx_lost"] + r[c]["rx_corrupt"] for c in r) > 0
    assert sim.state()["collisions"] == 0 and sim.cmd("s 1")["resets"] == 1 and sim.state()["rfctl_resets"] == 0


def test_hostile_traffic_to_each_robot_through_the_controller_resets_no_chip(sim_factory):
    """The flood of the one-robot test, aimed at each robot in turn through the controller: noise,
    a move to an absent robot, bad-CRC and truncated frames, over-long lines, at the UART's full rate
    for 1.5 s each. The controller forwards only frame lines (its queue drops what the channel cannot
    carry); no chip resets, no robot moves, and afterwards each robot moves exactly once."""
    sim = _fleet_sim(sim_factory, "--ids", "1,2,3")
    rng = random.Random(5)
    with open_raw(sim.port) as ser:
        for rid in (1, 2, 3):
            stream = _flood_stream(54, 0x2000, rng).replace(b"$01", b"$%02X" % rid).replace(b"$02", b"$09")
            _write_all(ser, stream)
            sim.wait(lambda s: s["rx_queued"] == 0, timeout_s=20)
        time.sleep(0.8)                                      # the controller's queue: 6 frames at most
        ser.reset_input_buffer()
    assert [sim.cmd(f"s {i}")["resets"] for i in range(3)] == [0, 0, 0] and sim.state()["rfctl_resets"] == 0
    assert [_rises(sim, i) for i in range(3)] == [[0] * 4] * 3
    with Fleet(sim.port, [1, 2, 3]) as fleet:
        assert all(s.rejected > 0 for s in fleet.status_all().values())
        fleet.move_all({r: dict(moves=["strafe_left"], linear=25, standby_ms=0) for r in (1, 2, 3)})
        assert [s.lateral for s in fleet.wait_idle(poll_s=0.02).values()] == [-25] * 3
    assert [_rises(sim, i) for i in range(3)] == [[25] * 4] * 3
