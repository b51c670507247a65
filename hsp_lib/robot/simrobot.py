"""The simulated robot behind a real serial port: ``python -m hsp_lib.robot.simrobot`` (the embedded default).

It opens a pty, prints one JSON line ``{"port": "/dev/pts/N", "pose_file": ..., "pid": ...}`` and
then behaves like the paper's robot behind its RF controller (Sections 4.1-4.2): it decodes the
frames of :mod:`hsp_lib.robot.protocol`, answers ACK/NACK/status, executes each sequence at most once and
moves an omni-wheeled robot in continuous space by encoder counts, using *hidden* calibration
constants (counts per cm and per degree; by default drawn from ``--seed`` within ±15 % of Table 3's
2070 per 30 cm and 900 per 90 degrees, so calibration has something to find). Floor slip and noise
are of the paper's size: turns land within about 3 degrees, lines within about 1 cm. Faults on
demand: packet loss, corrupted frames (both directions), ACK loss. Boxes (``--boxes``) stop a straight
move where the plate touches one: a bump, counted in the report and the pose file (its bumper). A
watchdog stops the motors when no valid frame has arrived for ``--watchdog-s`` (wall time) while
moving. SIGUSR1 resets it (motors off, sequence forgotten, a new session, as the firmware's boot does).

Its true pose (cm and degrees, :mod:`hsp_lib.vision.rig`'s convention) goes to ``pose_file`` (JSON,
replaced atomically), which :class:`hsp_lib.robot.camera.SimCamera` renders. On SIGTERM/SIGINT it stops
the motors and writes ``report_file``: every executed sequence, fault counts, the final state and
the hidden constants, which the tests and the reliability bench check against what the host did.

The process also ends when its parent does (a host killed without stopping it leaves no orphan).
Motion runs ``--time-scale`` times faster than the wall clock (1 = real time); standby times are
in simulated time, timeouts and the watchdog in wall time. :class:`SimRobotProcess` starts one and
ends it by its process id.

A fleet (``--fleet``, or :class:`SimRobotProcess` with a list of SimParams) is several robots
behind the one pty, as behind one RF controller: each with its own id, serial, hidden
calibration, slip, faults and session, and its own pose file (``pose_<i>.json``). Every frame
reaches every robot that is switched on; two replies to one frame collide and are both lost.
Robots are reset, switched off and on one by one through the process's stdin.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import termios
import time
import tty
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from ..vision import boxes as B
from ..vision.rig import RIG
from . import protocol as P

ARENA_W_CM, ARENA_H_CM = RIG.view_w_cm, RIG.view_h_cm  # the floor the camera sees
PAPER_COUNTS_PER_CM = 2070 / 30.0                       # Table 3, the one-unit row
PAPER_COUNTS_PER_DEG = 900 / 90.0                       # Table 3, the 90-degree row
ROBOT_RADIUS_CM = RIG.robot_radius_cm
CONFIG_WINDOW_S = 5.0                                   # a configuration commit must follow its prepare within this


@dataclass
class SimParams:
    """Everything the simulated robot is; the defaults are the paper's rig."""
    robot_id: int = 1
    seed: int = 0
    counts_per_cm: float = 0.0        # hidden constant; 0 draws it from the seed (Table 3 x U(0.85, 1.15))
    counts_per_deg: float = 0.0       # hidden constant; 0 draws it likewise
    speed_cm_s: float = 25.0          # linear speed at PWM 255 (N20 105 rpm, 50 mm wheels: about 27 cm/s)
    turn_deg_s: float = 120.0         # turning speed at PWM 255
    slip_sd: float = 0.012            # relative sd of the distance/angle actually covered (floor slip)
    linear_noise_cm: float = 0.35     # absolute sd added to each linear move
    turn_noise_deg: float = 1.0       # absolute sd added to each turn
    drift_deg_per_m: float = 1.0      # sd of the heading change a linear move of 1 m picks up
    lateral_cm_per_m: float = 0.8     # sd of the sideways error a linear move of 1 m picks up
    p_loss: float = 0.0               # probability an incoming frame is lost
    p_corrupt: float = 0.0            # probability a frame (either way) has a byte flipped
    p_ack_loss: float = 0.0           # probability a reply is lost
    time_scale: float = 1.0           # simulated seconds per wall second
    watchdog_s: float = 1.0           # wall seconds without a valid frame before the motors stop
    session: int = -1                 # the first boot's session (0..65535); -1 draws it at random (a
    #                                   process start is a power-up of a robot whose EEPROM counter is unknown)
    serial: int = -1                  # the robot's factory serial (32 bit, configuration frames name it);
    #                                   -1: 0x48530000 + the seed's low 16 bits
    x: float = 105.0                  # initial pose, cm / degrees
    y: float = 78.75
    heading: float = 0.0
    boxes: str = ""                   # boxes on the floor: hsp_lib.vision.boxes.to_json ("" none)

    def serial_number(self) -> int:
        return self.serial if self.serial >= 0 else 0x48530000 + (self.seed & 0xFFFF)

    def hidden(self) -> tuple[float, float]:
        rng = np.random.default_rng([self.seed, 7])
        cpc = self.counts_per_cm or PAPER_COUNTS_PER_CM * rng.uniform(0.85, 1.15)
        cpd = self.counts_per_deg or PAPER_COUNTS_PER_DEG * rng.uniform(0.85, 1.15)
        return float(cpc), float(cpd)


@dataclass
class _Motion:
    start: tuple
    end: tuple
    t0: float
    duration: float
    pause: float                      # standby after the move (discrete mode)
    axis: int = 0                     # odometry counter the move drives (0 linear, 1 lateral, 2 rotation)
    counts: int = 0                   # signed encoder counts of the whole move
    odo0: int = 0                     # that counter when the move began


@dataclass
class SimRobot:
    """The robot's state machine, independent of any port (the process wraps it around a pty)."""
    params: SimParams
    pose: list = field(default_factory=list)

    def __post_init__(self) -> None:
        p = self.params
        self.rng = np.random.default_rng([p.seed, 11])
        self.fault_rng = np.random.default_rng([p.seed, 13])
        self.cpc, self.cpd = p.hidden()
        self.pose = [p.x, p.y, p.heading % 360.0]
        self.boxes, self.box_spec = B.from_json(p.boxes)
        self.bumps: list[dict] = []           # {t, move, at}: each move a box stopped short
        self.queue: list[tuple[str, P.MovePacket]] = []
        self.motion: _Motion | None = None
        self.last_seq, self.seq_known = 0, False
        self.session = p.session if p.session >= 0 else int.from_bytes(os.urandom(2), "little")
        if not 0 <= self.session <= 0xFFFF:
            raise ValueError(f"session must be -1 (random) or 0..65535, got {p.session!r}")
        self.odo = [0, 0, 0]
        self.state = "I"
        self.rejected = 0
        self.last_valid_wall = time.monotonic()
        self.executed: list[dict] = []
        self.counts = dict(frames_in=0, lost=0, corrupted_in=0, corrupted_out=0, acks_lost=0, nacks=0,
                           duplicates=0, busy=0, queries=0, watchdog_stops=0, stops=0, foreign=0,
                           wrong_session=0, resets=0, estops=0, estop_refused=0, configured=0)
        self.robot_id = p.robot_id            # the id in its EEPROM (a configuration command changes it)
        self.serial = p.serial_number()
        if not 0 <= self.serial <= 0xFFFFFFFF:
            raise ValueError(f"serial must be -1 or 0..0xFFFFFFFF, got {p.serial!r}")
        self._prepared: tuple | None = None   # (prepare CRC, new id, wall time) of the last config prepare
        self._committed: tuple | None = None  # (prepare CRC, new id) of the last commit
        self.last_command: str | None = None  # "M" or "S", the last executed

    # ----------------------------------------------------------------------------- radio
    def receive(self, line: bytes, now: float) -> list[bytes]:
        """One incoming frame line -> the reply lines to send (faults applied)."""
        self.counts["frames_in"] += 1
        if self.fault_rng.random() < self.params.p_loss:
            self.counts["lost"] += 1
            return []
        if self.fault_rng.random() < self.params.p_corrupt and len(line) > 2:
            line = self._corrupt(line)
            self.counts["corrupted_in"] += 1
        reply = self._handle(line, now)
        if reply is None:
            return []
        if self.fault_rng.random() < self.params.p_ack_loss:
            self.counts["acks_lost"] += 1
            return []
        if self.fault_rng.random() < self.params.p_corrupt:
            reply = self._corrupt(reply)
            self.counts["corrupted_out"] += 1
        return [reply]

    def _corrupt(self, line: bytes) -> bytes:
        b = bytearray(line)
        i = int(self.fault_rng.integers(1, len(b) - 1))    # keep the '$' and the newline: a garbled frame
        b[i] = (b[i] ^ (1 << int(self.fault_rng.integers(0, 7)))) or 0x30
        return bytes(b)

    def _handle(self, line: bytes, now: float) -> bytes | None:
        rid = self.robot_id
        try:
            f = P.decode(line)
        except P.ProtocolError as e:
            self.rejected += 1
            hdr = P.parse_header(line)
            if hdr is None or hdr[0] != rid or hdr[2] not in "MSQ" or P.crc_field(line) is None:
                return None                   # no NACK it could be bound to, or not ours to answer
            self.counts["nacks"] += 1
            return P.reply_frame(rid, line, "N", P.NACK_CRC if e.reason == "crc" else P.NACK_FORMAT)
        if f.type == "X":                     # the emergency stop of every robot: stop, latch, no reply
            self.counts["estops"] += 1
            self._halt(now)
            self.state = "X"
            return None
        if f.type == "C":
            return self._configure(f)
        if f.robot_id != rid:
            self.counts["foreign"] += 1
            return None
        if f.type not in P.HOST_TYPES:
            self.rejected += 1
            return None
        self.last_valid_wall = time.monotonic()
        if f.type == "Q":
            self.counts["queries"] += 1
            return P.reply_frame(rid, f, "R", self.status().encode())
        v = P.verdict(self.session, self.seq_known, self.last_seq, f.session, f.seq)
        if v == P.NACK_SESSION:
            self.counts["wrong_session"] += 1
            return P.reply_frame(rid, f, "N", P.NACK_SESSION)
        if v == P.ACK_DUPLICATE:
            self.counts["duplicates"] += 1
            return P.reply_frame(rid, f, "A", P.ACK_DUPLICATE)
        if f.type == "M" and self.state == "X":
            self.counts["estop_refused"] += 1
            return P.reply_frame(rid, f, "N", P.NACK_ESTOP)
        if f.type == "M" and self.state == "M":
            self.counts["busy"] += 1
            return P.reply_frame(rid, f, "N", P.NACK_BUSY)
        self.last_seq, self.seq_known = f.seq, True
        self.executed.append({"seq": f.seq, "type": f.type, "payload": f.payload, "t": now,
                              "session": self.session, "robot_id": rid})
        self.last_command = f.type
        if f.type == "S":
            self.counts["stops"] += 1
            self._halt(now)
            self.state = "I"
        else:
            pk = f.move()
            self.queue = [(m, pk) for m in pk.moves]
            self.state = "M"
            self._advance(now)
        return P.reply_frame(rid, f, "A", P.ACK_EXECUTED)

    def _configure(self, f: P.Frame) -> bytes | None:
        """A configuration frame (the firmware's rules): only the robot whose serial it names answers;
        a prepare is acknowledged from the current id; a commit that carries the CRC of that prepare
        (and its id) within CONFIG_WINDOW_S writes the new id and is acknowledged from it; a retry of
        the last commit is a duplicate; any other commit is refused N F. Not while moving (N B)."""
        c = P.parse_config(f.payload)
        if c.serial != self.serial:
            return None
        rid, wall = self.robot_id, time.monotonic()
        if self.state == "M":
            return P.reply_frame(rid, f, "N", P.NACK_BUSY)
        if c.step == P.CONFIG_PREPARE:
            self._prepared = (f.crc, c.new_id, wall)
            return P.reply_frame(rid, f, "A", P.ACK_EXECUTED)
        pr = self._prepared
        if pr is not None and pr[:2] == (c.prepare_crc, c.new_id) and wall - pr[2] <= CONFIG_WINDOW_S:
            self.robot_id, self._committed, self._prepared = c.new_id, (c.prepare_crc, c.new_id), None
            self.counts["configured"] += 1
            return P.reply_frame(self.robot_id, f, "A", P.ACK_EXECUTED)
        if self._committed == (c.prepare_crc, c.new_id) and rid == c.new_id:
            return P.reply_frame(rid, f, "A", P.ACK_DUPLICATE)
        return P.reply_frame(rid, f, "N", P.NACK_FORMAT)

    def status(self) -> P.Status:
        linear, lateral, rotation = self.odo
        return P.Status(self.state, self.seq_known, self.last_seq, linear, lateral, rotation, self.rejected, self.session)

    def reset(self, now: float):
        """What a power cycle or watchdog reset does to the firmware: motors off, the sequence and the
        odometry forgotten, the boot counter (the session) one up. The pose stays where the robot is."""
        self._halt(now)
        self.state, self.last_seq, self.seq_known = "I", 0, False
        self.odo, self.rejected = [0, 0, 0], 0
        self.session = (self.session + 1) & 0xFFFF
        self._prepared = None                 # RAM: a configuration prepare does not survive a boot
        self.counts["resets"] += 1

    # ----------------------------------------------------------------------------- motion
    def _plan(self, move: str, pk: P.MovePacket, now: float) -> _Motion:
        p, r = self.params, self.rng
        x, y, h = self.pose
        speed = max(pk.pwm, 30) / 255.0
        pause = pk.standby_ms / 1000.0 if pk.mode == P.MODE_DISCRETE else 0.0
        if move == "stop":
            return _Motion((x, y, h), (x, y, h), now, 0.0, pause)
        if move in P.TURN_MOVES:
            sign = 1.0 if move == "turn_right" else -1.0
            ang = pk.rotation / self.cpd
            ang = ang * (1 + r.normal(0, p.slip_sd)) + r.normal(0, p.turn_noise_deg) * (ang > 0)
            return _Motion((x, y, h), (x, y, h + sign * ang), now, abs(ang) / (p.turn_deg_s * speed), pause,
                           2, int(sign * pk.rotation), self.odo[2])
        dist = pk.linear / self.cpc
        real = dist * (1 + r.normal(0, p.slip_sd)) + r.normal(0, p.linear_noise_cm) * (dist > 0)
        rel = {"forward": 0.0, "backward": 180.0, "strafe_right": 90.0, "strafe_left": -90.0}[move]
        a = math.radians(h + rel)
        side = r.normal(0, p.lateral_cm_per_m) * dist / 100.0
        ex = x + real * math.cos(a) - side * math.sin(a)
        ey = y + real * math.sin(a) + side * math.cos(a)
        ex = min(max(ex, ROBOT_RADIUS_CM), ARENA_W_CM - ROBOT_RADIUS_CM)       # the arena's walls
        ey = min(max(ey, ROBOT_RADIUS_CM), ARENA_H_CM - ROBOT_RADIUS_CM)
        ex, ey, bumped = B.stop_before(self.boxes, (x, y), (ex, ey), ROBOT_RADIUS_CM, self.box_spec)
        if bumped:
            self.bumps.append({"t": now, "move": move, "at": [ex, ey]})
        dh = r.normal(0, p.drift_deg_per_m) * dist / 100.0
        axis = 0 if move in ("forward", "backward") else 1
        counts = pk.linear if move in ("forward", "strafe_right") else -pk.linear
        return _Motion((x, y, h), (ex, ey, h + dh), now, abs(dist) / (p.speed_cm_s * speed), pause,
                       axis, counts, self.odo[axis])

    def _advance(self, now: float):
        """Bring the motion up to simulated time ``now``."""
        while True:
            if self.motion is None:
                if not self.queue:
                    if self.state == "M":
                        self.state = "I"
                    return
                move, pk = self.queue.pop(0)
                self.motion = self._plan(move, pk, now)
            m = self.motion
            u = 1.0 if m.duration <= 0 else min(1.0, (now - m.t0) / m.duration)
            self.pose = [m.start[i] + u * (m.end[i] - m.start[i]) for i in range(3)]
            self.pose[2] %= 360.0
            self.odo[m.axis] = m.odo0 + int(round(u * m.counts))   # what the encoders have counted so far
            if now < m.t0 + m.duration + m.pause:
                return
            self.motion = None

    def _halt(self, now: float):
        if self.motion is not None:
            self._advance(now)
        self.motion, self.queue = None, []

    def tick(self, now: float):
        if self.state == "M":
            self._advance(now)
            if self.state == "M" and time.monotonic() - self.last_valid_wall > self.params.watchdog_s:
                self._halt(now)
                self.state = "W"
                self.counts["watchdog_stops"] += 1

    def report(self) -> dict:
        return {"executed": self.executed, "counts": {**self.counts, "bumps": len(self.bumps)}, "bumps": self.bumps,
                "state": self.state, "robot_id": self.robot_id, "serial": self.serial, "moving": self.state == "M",
                "last_command": self.last_command, "pose": {"x": self.pose[0], "y": self.pose[1], "heading": self.pose[2]},
                "odometry": self.odo, "hidden": {"counts_per_cm": self.cpc, "counts_per_deg": self.cpd},
                "params": asdict(self.params)}


def _write_json(path: Path, obj: dict):
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


def _pose_path(pose_file: Path, i: int, n: int) -> Path:
    """Robot ``i``'s pose file: ``pose_file`` itself for one robot, ``<stem>_<i><suffix>`` in a fleet."""
    return pose_file if n == 1 else pose_file.with_name(f"{pose_file.stem}_{i}{pose_file.suffix}")


def serve(params: SimParams | list[SimParams], pose_file: Path, report_file: Path, out=sys.stdout,
          control: IO[str] | None = None):
    """Run the simulated robot (or a fleet: a list of SimParams, all behind the one pty, as
    behind one RF controller) on a fresh pty until SIGTERM/SIGINT. In a fleet every frame reaches
    every robot that is switched on, each with its own faults; when more than one robot answers one
    frame (two robots of one id), the replies collide on air and none arrives. ``control`` (a fleet's
    stdin) takes ``reset I``, ``off I`` (switched off: motors stop, it hears and says nothing) and
    ``on I`` (powered up again: a new session), robot I counted from 0."""
    plist = params if isinstance(params, list) else [params]
    if not plist:
        raise ValueError("a fleet needs at least one robot")
    master, slave = os.openpty()
    tty.setraw(slave)
    attrs = termios.tcgetattr(slave)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    os.set_blocking(master, False)
    robots = [SimRobot(p) for p in plist]
    ids = [r.robot_id for r in robots]
    on = [True] * len(robots)
    collisions = 0
    reader = P.FrameReader()
    stop = {"flag": False}

    def on_signal(*_):
        stop["flag"] = True
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGUSR1, lambda *_: stop.__setitem__("reset", True))     # a reset of every robot
    wall0 = time.monotonic()
    parent = os.getppid()                # if the host dies without ending us (SIGKILL, crash), we end too
    scale = plist[0].time_scale

    def sim_now():
        return (time.monotonic() - wall0) * scale

    paths = [_pose_path(pose_file, i, len(robots)) for i in range(len(robots))]

    def publish(i):
        r = robots[i]
        _write_json(paths[i], {"x": r.pose[0], "y": r.pose[1], "heading": r.pose[2], "moving": r.state == "M",
                               "t": time.time(), "robot_id": r.robot_id, "on": on[i], "bumps": len(r.bumps)})

    def command(line: str):
        parts = line.split()
        if len(parts) == 2 and parts[0] in ("reset", "off", "on") and parts[1].isdigit() and int(parts[1]) < len(robots):
            i = int(parts[1])
            if parts[0] == "off":
                robots[i]._halt(sim_now())
                robots[i].state, on[i] = "I", False
            elif parts[0] == "reset" or not on[i]:
                robots[i].reset(sim_now())
                on[i] = True
    for i in range(len(robots)):
        publish(i)
    info = {"port": os.ttyname(slave), "pose_file": str(pose_file), "report_file": str(report_file), "pid": os.getpid()}
    if isinstance(params, list):
        info.update(pose_files=[str(q) for q in paths], robot_ids=ids)
    print(json.dumps(info), file=out, flush=True)
    last_pose: list = [None] * len(robots)
    pending = b""
    try:
        while not stop["flag"]:
            if os.getppid() != parent:
                break
            fds = [master] + ([control] if control is not None else [])
            try:
                r, _, _ = select.select(fds, [], [], 0.005)
            except InterruptedError:
                continue
            if control is not None and control in r:
                chunk = os.read(control.fileno(), 4096)     # not readline: its buffer would hide lines from select
                if not chunk:
                    control = None                # the host closed our stdin: no more commands
                pending += chunk
                while b"\n" in pending:
                    cmd, pending = pending.split(b"\n", 1)
                    command(cmd.decode("ascii", "replace"))
            if master in r:
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:           # no client has the slave open: nothing to read
                    data = b""
                    time.sleep(0.005)
                for line in reader.feed(data):
                    reps = [rep for i, rb in enumerate(robots) if on[i] for rep in rb.receive(line, sim_now())]
                    if len(reps) > 1:
                        collisions += 1       # two robots answered one frame at once: both lost on air
                        continue
                    for rep in reps:
                        try:
                            os.write(master, rep)
                        except OSError:
                            pass
            if stop.pop("reset", False):
                for rb in robots:
                    rb.reset(sim_now())
            for i, rb in enumerate(robots):
                if on[i]:
                    rb.tick(sim_now())
                if (rb.pose, rb.state) != last_pose[i]:
                    publish(i)
                    last_pose[i] = (list(rb.pose), rb.state)
    finally:
        for i, rb in enumerate(robots):
            rb._halt(sim_now())
            if rb.state == "M":
                rb.state = "I"
            publish(i)
        rep_all = robots[0].report() if not isinstance(params, list) else \
            {"robots": [rb.report() for rb in robots], "collisions": collisions, "on": on}
        _write_json(report_file, rep_all)
        os.close(master)
        os.close(slave)


class SimRobotProcess:
    """Start ``python -m hsp_lib.robot.simrobot`` with ``params`` (a list of SimParams: a fleet
    behind the one pty); ``port`` is its pty. ``stop()`` ends it by pid (SIGTERM, then SIGKILL) and
    returns its report. Also a context manager."""

    def __init__(self, params: SimParams | list[SimParams] | None = None, workdir: str | Path | None = None,
                 start_timeout_s: float = 20):
        self.params = params or SimParams()
        self.fleet = isinstance(self.params, list)
        plist = self.params if isinstance(self.params, list) else [self.params]
        self._own_dir = workdir is None
        self.dir = Path(workdir or tempfile.mkdtemp(prefix="hsp-sim-"))
        self.dir.mkdir(parents=True, exist_ok=True)
        self.pose_file = self.dir / "pose.json"
        self.pose_files = [_pose_path(self.pose_file, i, len(plist)) for i in range(len(plist))] if self.fleet \
            else [self.pose_file]
        self.report_file = self.dir / "report.json"
        args = [sys.executable, "-m", "hsp_lib.robot.simrobot", "--pose-file", str(self.pose_file),
                "--report-file", str(self.report_file)]
        if self.fleet:
            fleet_file = self.dir / "fleet.json"
            fleet_file.write_text(json.dumps([asdict(q) for q in plist]))
            args += ["--fleet", str(fleet_file)]
        else:
            for k, v in asdict(plist[0]).items():
                args += [f"--{k.replace('_', '-')}", str(v)]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        self.stderr_file = self.dir / "stderr.txt"
        self._err = open(self.stderr_file, "w")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self._err, text=True, env=env,
                                     stdin=subprocess.PIPE if self.fleet else subprocess.DEVNULL)
        self.pid = self.proc.pid
        out = self.proc.stdout
        assert out is not None                       # stdout=PIPE
        self._out: IO[str] = out
        r, _, _ = select.select([self._out], [], [], start_timeout_s)
        line = self._out.readline() if r else ""
        if not line:
            self.proc.kill()
            self.proc.wait(5)
            self._err.close()
            err = self.stderr_file.read_text()[-2000:]
            raise RuntimeError(f"simulated robot did not start within {start_timeout_s:.0f} s: {err}")
        info = json.loads(line)
        self.port = info["port"]
        self.robot_ids = info.get("robot_ids", [plist[0].robot_id])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def pose(self, i: int = 0) -> dict:
        """Robot ``i``'s true pose (fleet order; 0 for one robot)."""
        return json.loads(self.pose_files[i].read_text())

    def reset(self, i: int | None = None):
        """Reset the robot (SIGUSR1; in a fleet robot ``i``, None: every one): as a watchdog or
        power cycle would, it forgets its sequence and boots into a new session."""
        if i is None:
            self.proc.send_signal(signal.SIGUSR1)
        else:
            self._control(f"reset {i}")

    def switch(self, i: int, on: bool):
        """Switch fleet robot ``i`` off (motors stop, it hears and answers nothing) or on (it boots)."""
        self._control(f"{'on' if on else 'off'} {i}")

    def _control(self, line: str):
        if not self.fleet or self.proc.stdin is None:
            raise ValueError("robot-by-robot control is for a fleet (SimRobotProcess with a list of SimParams)")
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    # Signals go through Popen, never os.kill(self.pid): another thread may be inside proc.wait()
    # (a test's timer that kills the robot mid-run), and then poll() cannot see that the child is
    # gone while its pid is already reaped. Popen.send_signal re-polls under its lock and ignores a
    # child that has vanished, so stop() after kill() in another thread is safe.
    def kill(self):
        """End it abruptly (the port vanishes): the mid-run failure the tests inject."""
        self.proc.kill()
        self.proc.wait(5)

    def stop(self, timeout_s: float = 10) -> dict | None:
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._out.close()
        if self.proc.stdin is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
        self._err.close()
        report = json.loads(self.report_file.read_text()) if self.report_file.exists() else None
        if self._own_dir:
            shutil.rmtree(self.dir, ignore_errors=True)
        return report

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.robot.simrobot", description=__doc__.split("\n")[0])
    ap.add_argument("--pose-file", default=None)
    ap.add_argument("--report-file", default=None)
    ap.add_argument("--fleet", default=None, help="a JSON file: a list of SimParams fields, one robot each, all behind "
                                                  "one pty (the other robot options are then ignored)")
    for k, v in asdict(SimParams()).items():
        ap.add_argument(f"--{k.replace('_', '-')}", type=type(v), default=v)
    a = ap.parse_args(argv)
    d = vars(a)
    tmp = Path(tempfile.mkdtemp(prefix="hsp-sim-"))
    pose_file = Path(d.pop("pose_file") or tmp / "pose.json")
    report_file = Path(d.pop("report_file") or tmp / "report.json")
    fleet = d.pop("fleet")
    if fleet:
        serve([SimParams(**q) for q in json.loads(Path(fleet).read_text())], pose_file, report_file, control=sys.stdin)
    else:
        serve(SimParams(**d), pose_file, report_file)


if __name__ == "__main__":
    main()
