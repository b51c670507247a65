"""The host side of the radio link: frames over any pyserial port, with timeouts, retries and exactly-once moves.

``RobotLink(port)`` opens ``port`` with ``serial.serial_for_url``, so a device path
(``/dev/ttyUSB0``, the RF controller), a pty (the simulated robot), ``socket://host:port`` and
``loop://`` all work unchanged. It is stop-and-wait: each command gets a sequence number and is
re-sent with the *same* number, after a jittered back-off, until the robot answers it; the robot
executes a sequence at most once (see :mod:`hsp_lib.robot.protocol`), so a retry after a lost ACK never
moves it twice. Replies with another sequence, another robot id, another echo (the CRC of the frame
they answer) or a bad CRC are ignored.

Opening a link reads the robot's status (``sync``): its session (moves and stops must carry it)
and its last executed sequence (the link continues after it). A stop counts as done only when the
robot executed it (``A E``) or its status shows it is not moving: a stop answered "duplicate" (its
sequence was stale: another host commanded the robot meanwhile) is re-sent with a fresh sequence,
so each stop costs one status query more.
A move answered "wrong session" (``N S``: the robot restarted) is not re-sent: the link re-reads
the status and raises :class:`RobotRestarted`, because whether the robot had already executed it
before the reset cannot be known; the caller re-plans from a fresh pose.

Every reply is matched by robot id, sequence *and* the echo of the CRC of the frame it answers
(protocol version 2), so a reply to another host's frame, or to an older frame of the same
sequence, never counts. A move refused ``N X`` (the robot's emergency stop is latched) raises
:class:`RobotEStopped`; a stop to that robot releases it. Several links can share one port (one
RF controller, several robots): :class:`Channel` holds the port and a lock each exchange holds
(see :mod:`hsp_lib.robot.fleet`).

Errors name the port (and ``robot_id`` the robot): :class:`PortUnavailable` (cannot open: missing, unplugged, busy),
:class:`RobotNotResponding` (no valid answer after every retry; :class:`RobotRefused` when it
answered but refused every try, with what it answered), :class:`RobotRestarted`, :class:`LinkLost`
(the port vanished mid-run). ``close()`` (and leaving a ``with`` block, also on an exception)
always tries a stop first and returns whether the robot is known to be stopped.
"""
from __future__ import annotations

import random
import threading
import time
from dataclasses import dataclass, field

import serial

from . import protocol as P


class LinkError(RuntimeError):
    """A link failure; ``port`` names the port, ``robot_id`` the robot (None: not one robot's)."""

    def __init__(self, port: str, message: str, robot_id: int | None = None):
        super().__init__(f"{port}: {message}")
        self.port = port
        self.robot_id = robot_id


class PortUnavailable(LinkError):
    """The port cannot be opened."""


class RobotNotResponding(LinkError):
    """No valid answer after every retry."""


class RobotRefused(RobotNotResponding):
    """The robot answered every try, but with a NACK (``answers``: reason -> count)."""

    def __init__(self, port: str, message: str, answers: dict, robot_id: int | None = None):
        super().__init__(port, message, robot_id)
        self.answers = dict(answers)


class RobotRestarted(LinkError):
    """The robot answered "wrong session": it restarted since the link read its status (a move is
    then not re-sent; the link has read the new session)."""


class RobotEStopped(LinkError):
    """The robot refused a move ``N X``: its emergency stop is latched (a stop to it releases it)."""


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
    resyncs: int = 0                  # status re-read after a stale sequence or a new session

    def as_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def open_port(url: str, baudrate: int = 57600, timeout: float = 0.02) -> serial.SerialBase:
    """Open ``url`` exclusively (POSIX lock where the port supports it). Raises PortUnavailable."""
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, write_timeout=1.0, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as e:
        raise PortUnavailable(url, f"cannot open the robot's serial port ({e}); is the RF controller plugged in, "
                                   "the path right, and no other program using it?") from None


class Channel:
    """One serial port and its frame reader, shared by the links to the robots behind one RF
    controller; each exchange (one frame and the wait for its reply) holds ``lock``, so the host
    has one frame on the channel at a time and a reply is read by the link that waits for it."""

    def __init__(self, url: str, baudrate: int = 57600):
        self.url = url
        self.port = open_port(url, baudrate)
        self.reader = P.FrameReader()
        self.lock = threading.RLock()
        self.estop = threading.Event()       # set by an emergency stop: no move frame goes out, not even a retry
        self.closed = False

    def write(self, data: bytes, robot_id: int | None = None):
        try:
            self.port.write(data)
            self.port.flush()
        except (serial.SerialException, OSError) as e:
            raise LinkLost(self.url, f"writing to the port failed ({e}): the port vanished", robot_id) from None

    def read_frames(self, robot_id: int | None = None) -> list[bytes]:
        try:
            n = self.port.in_waiting
            data = self.port.read(n or 1)
        except (serial.SerialException, OSError) as e:
            raise LinkLost(self.url, f"reading the port failed ({e}): the port vanished", robot_id) from None
        return self.reader.feed(data) if data else []

    def drain(self, robot_id: int | None = None) -> int:
        """Discard what is waiting on the port; returns how many frame lines that was."""
        n = 0
        try:
            while self.port.in_waiting:
                n += len(self.reader.feed(self.port.read(self.port.in_waiting)))
        except (serial.SerialException, OSError) as e:
            raise LinkLost(self.url, f"reading the port failed ({e}): the port vanished", robot_id) from None
        return n

    def close(self):
        if not self.closed:
            self.closed = True
            try:
                self.port.close()
            except Exception:
                pass


class RobotLink:
    """Stop-and-wait command link to one robot."""

    def __init__(self, port: str | Channel, robot_id: int = 1, *, baudrate: int = 57600, reply_timeout_s: float = 0.25,
                 retries: int = 10, backoff_s: float = 0.02, jitter_s: float = 0.05, seed: int | None = None,
                 log=None, sync: bool = True):
        """Open ``port`` (or share the open :class:`Channel` ``port``; then ``close`` leaves it open)
        and (``sync``) read the robot's status; a robot that does not answer raises
        :class:`RobotNotResponding` here, with a port of its own closed again."""
        if not 0 <= robot_id <= 0xFE:
            raise ValueError(f"robot_id must be 0..254 (255 is the broadcast id), got {robot_id!r}")
        if retries < 0 or reply_timeout_s <= 0:
            raise ValueError("retries must be >= 0 and reply_timeout_s > 0")
        self.robot_id = robot_id
        self.reply_timeout_s, self.retries = reply_timeout_s, retries
        self.backoff_s, self.jitter_s = backoff_s, jitter_s
        self.rng = random.Random(seed)
        self.log = log                       # callable(event: dict) or None
        self.stats = LinkStats()
        self.seq = 0
        self.session: int | None = None      # the robot's session, learnt from its status
        self.last_attempt = 0
        self._own_channel = not isinstance(port, Channel)
        self.channel = Channel(port, baudrate) if isinstance(port, str) else port
        self.url = self.channel.url
        self._closed = False
        if sync:
            try:
                self.sync()
            except BaseException:
                self.close(stop=False)
                raise

    @property
    def port(self) -> serial.SerialBase:
        return self.channel.port

    @property
    def reader(self) -> P.FrameReader:
        return self.channel.reader

    @reader.setter
    def reader(self, r: P.FrameReader):
        self.channel.reader = r

    # --------------------------------------------------------------------------- plumbing
    def _event(self, **e):
        if self.log is not None:
            self.log({"t": time.monotonic(), "robot_id": self.robot_id, **e})

    def _write(self, data: bytes):
        self.channel.write(data, self.robot_id)
        self.stats.frames_sent += 1

    def _read_frames(self, deadline: float) -> list[bytes]:
        return self.channel.read_frames(self.robot_id)

    def _drain(self):
        """Discard what arrived before this command was sent (nothing there can answer it)."""
        self.stats.stale_replies += self.channel.drain(self.robot_id)

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    def transact(self, typ: str, payload: str = "", *, until_nack: str = "", robot_id: int | None = None) -> P.Frame:
        """Send one command until it is answered; return the answering frame (A or R, or an N whose
        reason is in ``until_nack``). ``last_attempt`` says on which try (0: the first) it came. A
        reply counts only if it carries the id (``robot_id``, default this link's; a configuration
        frame to the broadcast id takes any), the sequence and the echo of this frame's CRC."""
        if self._closed:
            raise LinkError(self.url, "link is closed", self.robot_id)
        seq = self._next_seq()
        dest = self.robot_id if robot_id is None else robot_id
        f = P.Frame(dest, seq, typ, payload)
        frame, crc = f.encode(), f.crc
        want_id = None if dest == P.BROADCAST else dest
        self.stats.commands += 1
        answers: dict = {}
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
                time.sleep(self.backoff_s * min(attempt, 5) + self.rng.uniform(0, self.jitter_s))
            if typ == "M" and self.channel.estop.is_set():
                raise RobotEStopped(self.url, f"robot {dest}: the move seq {seq} was not sent"
                                              f"{' again' if attempt else ''}: the channel is emergency-stopped", dest)
            with self.channel.lock:
                if attempt == 0:
                    self._drain()
                r = self._attempt(frame, typ, seq, crc, want_id, attempt, payload, answers, until_nack)
            if r is not None:
                self.last_attempt = attempt
                return r
        tries = f"{self.retries + 1} tries ({self.reply_timeout_s:.2f} s each)"
        if answers:
            said = ", ".join(f"N {k} ({P.NACK_REASONS.get(k, '?')}) {n} times" for k, n in answers.items())
            silent = self.retries + 1 - sum(answers.values())
            raise RobotRefused(self.url, f"robot {dest} refused {typ} seq {seq} on all {tries}: it answered "
                                         f"{said}" + (f" and nothing {silent} times" if silent else ""), answers, dest)
        raise RobotNotResponding(self.url, f"robot {dest} did not answer {typ} seq {seq} after "
                                           f"{tries}; is it switched on and in range?", dest)

    def _attempt(self, frame: bytes, typ: str, seq: int, crc: int, want_id: int | None, attempt: int, payload: str,
                 answers: dict, until_nack: str) -> P.Frame | None:
        """One try: send ``frame``, wait ``reply_timeout_s`` for its reply; None on a timeout or a
        NACK to re-send after."""
        self._write(frame)
        self._event(ev="send", seq=seq, type=typ, payload=payload, attempt=attempt)
        deadline = time.monotonic() + self.reply_timeout_s
        while time.monotonic() < deadline:
            for line in self._read_frames(deadline):
                try:
                    r = P.decode(line)
                except P.ProtocolError:
                    self.stats.bad_replies += 1
                    continue
                if (want_id is not None and r.robot_id != want_id) or r.seq != seq or r.type not in P.ROBOT_TYPES \
                        or r.echo != crc:
                    self.stats.stale_replies += 1
                    continue
                if r.type == "N":
                    self.stats.nacks[r.payload] = self.stats.nacks.get(r.payload, 0) + 1
                    answers[r.payload] = answers.get(r.payload, 0) + 1
                    self._event(ev="nack", seq=seq, reason=r.payload)
                    return r if r.payload in until_nack else None      # else re-send (after the back-off)
                if typ == "Q" and r.type != "R" or typ != "Q" and r.type != "A":
                    self.stats.bad_replies += 1
                    continue
                if r.type == "A" and r.payload == P.ACK_DUPLICATE:
                    self.stats.duplicate_acks += 1
                self._event(ev="reply", seq=seq, type=r.type, payload=r.payload)
                return r
        self.stats.timeouts += 1
        return None

    # --------------------------------------------------------------------------- commands
    def status(self) -> P.Status:
        return self.transact("Q").status()

    def sync(self) -> P.Status:
        """Read the robot's status: learn its session and continue after its last executed sequence
        (the link does it on opening; again after a stale sequence or a new session)."""
        st = self.status()
        self.session = st.session
        if st.seq_known:
            self.seq = st.last_seq
        return st

    def _known_session(self) -> int:
        """The robot's session, read from its status first if the link has not learnt it yet."""
        if self.session is None:
            return self.sync().session
        return self.session

    def _resync(self, why: str) -> P.Status:
        self.stats.resyncs += 1
        self._event(ev="resync", why=why)
        return self.sync()

    def move(self, moves, linear: int = 0, rotation: int = 0, standby_ms: int = 250, pwm: int = 255,
             mode: int = P.MODE_DISCRETE) -> P.Frame:
        """Send one move packet; returns the robot's ``A`` (``E`` executed, or ``D``: a retry of this
        very frame after a lost ACK found it executed). Raises RobotRestarted on ``N S``."""
        pk = P.MovePacket(int(linear), int(rotation), int(standby_ms), int(pwm), int(mode), tuple(moves))
        for _ in range(3):
            r = self.transact("M", P.move_payload(self._known_session(), pk), until_nack=P.NACK_SESSION + P.NACK_ESTOP)
            if r.type == "N" and r.payload == P.NACK_ESTOP:
                raise RobotEStopped(self.url, f"robot {self.robot_id} refused the move seq {r.seq} (N X): its emergency "
                                              "stop is latched; a stop to it releases it", self.robot_id)
            if r.type == "N":
                old = self.session
                st = self._resync("wrong session")
                raise RobotRestarted(self.url, f"robot {self.robot_id} restarted (session {old:04X} -> "
                                               f"{st.session:04X}, state {P.STATES[st.state]}): the move seq {r.seq} "
                                               "was not executed now, and whether it ran before the reset is unknown",
                                     self.robot_id)
            if r.payload == P.ACK_DUPLICATE and self.last_attempt == 0:
                # the first try of this frame was a duplicate: its sequence was stale (another host
                # commanded the robot since we read its status), so it was never executed
                self._resync("stale sequence")
                continue
            return r
        raise RobotRefused(self.url, f"robot {self.robot_id} kept answering 'duplicate' to fresh sequences "
                                     "(another host is commanding it)", {P.ACK_DUPLICATE: 3}, self.robot_id)

    def stop(self) -> P.Frame:
        """Stop the robot; returns the robot's ``A`` once its status, read after it, shows it not
        moving. An ``A D`` (the sequence was stale: another host commanded the robot) or ``N S`` is
        no stop at all, so only the status counts; a robot still moving gets another stop with a
        fresh sequence (4 in all), then RobotRefused."""
        for _ in range(4):
            r = self.transact("S", P.stop_payload(self._known_session()), until_nack=P.NACK_SESSION)
            st = self.sync() if r.type == "A" else self._resync("wrong session")
            if not st.moving:
                return r
            self._event(ev="stop_not_honoured", seq=r.seq, reply=r.type + r.payload)
            self.stats.resyncs += 1
        raise RobotRefused(self.url, f"robot {self.robot_id} still moving after 4 stops ({P.STATES[st.state]}, "
                                     f"last seq {st.last_seq}, session {st.session:04X})", {r.payload: 4}, self.robot_id)

    def wait_idle(self, poll_s: float = 0.05, timeout_s: float = 30.0) -> P.Status:
        """Poll the status until the robot is not moving (the polls also feed its watchdog)."""
        t_end = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if not st.moving:
                return st
            if time.monotonic() > t_end:
                raise RobotNotResponding(self.url, f"robot {self.robot_id} still moving after {timeout_s:.0f} s",
                                         self.robot_id)
            time.sleep(poll_s)

    def close(self, stop: bool = True) -> bool:
        """Try a stop (unless ``stop`` is False), then close the port (unless it is a shared
        :class:`Channel`, which its owner closes). Returns whether the robot is
        known to be stopped (the stop executed, or its status showed it not moving)."""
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
        if self._own_channel:
            self.channel.close()
        return stopped

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
