"""The host side of the radio link: frames over any pyserial port, with timeouts, retries and exactly-once moves.

``RobotLink(port)`` opens ``port`` with ``serial.serial_for_url``, so a device path
(``/dev/ttyUSB0``, the RF controller), a pty (the simulated robot), ``socket://host:port`` and
``loop://`` all work unchanged. It is stop-and-wait: each command gets a sequence number and is
re-sent with the *same* number, after a jittered back-off, until the robot answers it; the robot
executes a sequence at most once (see :mod:`hsp_lib.robot.protocol`), so a retry after a lost ACK never
moves it twice. Replies with another sequence, another robot id or a bad CRC are ignored.

Errors name the port: :class:`PortUnavailable` (cannot open: missing, unplugged, busy),
:class:`RobotNotResponding` (no valid answer after every retry), :class:`LinkLost` (the port
vanished mid-run). ``close()`` (and leaving a ``with`` block, also on an exception) always tries a
stop first.
"""
from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

import serial

from . import protocol as P


class LinkError(RuntimeError):
    def __init__(self, port: str, message: str):
        super().__init__(f"{port}: {message}")
        self.port = port


class PortUnavailable(LinkError):
    """The port cannot be opened."""


class RobotNotResponding(LinkError):
    """No valid answer after every retry."""


class LinkLost(LinkError):
    """The port vanished (unplugged, simulator gone) while in use."""


@dataclass
class LinkStats:
    commands: int = 0
    frames_sent: int = 0
    retries: int = 0
    timeouts: int = 0
    nacks: dict = field(default_factory=dict)
    duplicate_acks: int = 0
    bad_replies: int = 0
    stale_replies: int = 0

    def as_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def open_port(url: str, baudrate: int = 57600, timeout: float = 0.02) -> serial.SerialBase:
    """Open ``url`` exclusively (POSIX lock where the port supports it). Raises PortUnavailable."""
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, write_timeout=1.0, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as e:
        raise PortUnavailable(url, f"cannot open the robot's serial port ({e}); is the RF controller plugged in, "
                                   "the path right, and no other program using it?") from None


class RobotLink:
    """Stop-and-wait command link to one robot."""

    def __init__(self, port: str, robot_id: int = 1, *, baudrate: int = 57600, reply_timeout_s: float = 0.25,
                 retries: int = 10, backoff_s: float = 0.02, jitter_s: float = 0.05, seed: int | None = None,
                 log=None):
        if not 0 <= robot_id <= 0xFF:
            raise ValueError(f"robot_id must be 0..255, got {robot_id!r}")
        if retries < 0 or reply_timeout_s <= 0:
            raise ValueError("retries must be >= 0 and reply_timeout_s > 0")
        self.url, self.robot_id = port, robot_id
        self.reply_timeout_s, self.retries = reply_timeout_s, retries
        self.backoff_s, self.jitter_s = backoff_s, jitter_s
        self.rng = random.Random(seed)
        self.log = log                       # callable(event: dict) or None
        self.stats = LinkStats()
        self.reader = P.FrameReader()
        self.seq = 0
        self.port = open_port(port, baudrate)
        self._closed = False

    # --------------------------------------------------------------------------- plumbing
    def _event(self, **e):
        if self.log is not None:
            self.log({"t": time.monotonic(), **e})

    def _write(self, data: bytes):
        try:
            self.port.write(data)
            self.port.flush()
        except (serial.SerialException, OSError) as e:
            raise LinkLost(self.url, f"writing to the port failed ({e}): the port vanished") from None
        self.stats.frames_sent += 1

    def _read_frames(self, deadline: float) -> list[bytes]:
        try:
            n = self.port.in_waiting
            data = self.port.read(n or 1)
        except (serial.SerialException, OSError) as e:
            raise LinkLost(self.url, f"reading the port failed ({e}): the port vanished") from None
        return self.reader.feed(data) if data else []

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    def transact(self, typ: str, payload: str = "") -> P.Frame:
        """Send one command until it is answered; return the answering frame (A or R)."""
        if self._closed:
            raise LinkError(self.url, "link is closed")
        seq = self._next_seq()
        frame = P.Frame(self.robot_id, seq, typ, payload).encode()
        self.stats.commands += 1
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
                time.sleep(self.backoff_s * min(attempt, 5) + self.rng.uniform(0, self.jitter_s))
            self._write(frame)
            self._event(ev="send", seq=seq, type=typ, payload=payload, attempt=attempt)
            deadline = time.monotonic() + self.reply_timeout_s
            nacked = False
            while not nacked and time.monotonic() < deadline:
                for line in self._read_frames(deadline):
                    try:
                        r = P.decode(line)
                    except P.ProtocolError:
                        self.stats.bad_replies += 1
                        continue
                    if r.robot_id != self.robot_id or r.seq != seq or r.type not in P.ROBOT_TYPES:
                        self.stats.stale_replies += 1
                        continue
                    if r.type == "N":
                        self.stats.nacks[r.payload] = self.stats.nacks.get(r.payload, 0) + 1
                        self._event(ev="nack", seq=seq, reason=r.payload)
                        nacked = True            # resend (after the back-off)
                        break
                    if typ == "Q" and r.type != "R" or typ != "Q" and r.type != "A":
                        self.stats.bad_replies += 1
                        continue
                    if r.type == "A" and r.payload == P.ACK_DUPLICATE:
                        self.stats.duplicate_acks += 1
                    self._event(ev="reply", seq=seq, type=r.type, payload=r.payload)
                    return r
            if not nacked:
                self.stats.timeouts += 1
        raise RobotNotResponding(self.url, f"robot {self.robot_id} did not answer {typ} seq {seq} after "
                                           f"{self.retries + 1} tries ({self.reply_timeout_s:.2f} s each); "
                                           "is it switched on and in range?")

    # --------------------------------------------------------------------------- commands
    def status(self) -> P.Status:
        return self.transact("Q").status()

    def sync(self) -> P.Status:
        """Read the robot's last executed sequence and continue after it (call once after opening)."""
        st = self.status()
        if st.seq_known and not P.is_newer(self.seq + 1, st.last_seq):
            self.seq = st.last_seq
        return st

    def move(self, moves, linear: int = 0, rotation: int = 0, standby_ms: int = 250, pwm: int = 255,
             mode: int = P.MODE_DISCRETE) -> P.Frame:
        pk = P.MovePacket(int(linear), int(rotation), int(standby_ms), int(pwm), int(mode), tuple(moves))
        return self.transact("M", pk.encode())

    def stop(self) -> P.Frame:
        return self.transact("S")

    def wait_idle(self, poll_s: float = 0.05, timeout_s: float = 30.0) -> P.Status:
        """Poll the status until the robot is not moving (the polls also feed its watchdog)."""
        t_end = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if not st.moving:
                return st
            if time.monotonic() > t_end:
                raise RobotNotResponding(self.url, f"robot still moving after {timeout_s:.0f} s")
            time.sleep(poll_s)

    def close(self, stop: bool = True) -> bool:
        """Try a stop (unless ``stop`` is False), then close the port. Returns whether the stop was acknowledged."""
        if self._closed:
            return False
        stopped = False
        if stop:
            try:
                self.stop()
                stopped = True
            except LinkError as e:
                self._event(ev="stop_failed", error=str(e))
        self._closed = True
        try:
            self.port.close()
        except Exception:
            pass
        return stopped

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
