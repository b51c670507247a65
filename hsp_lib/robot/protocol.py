"""The robot's wire format: the paper's command packet (Figures 14-15) inside a framed, checked radio frame.

The tables (every field, every type, the exactly-once rule, the reader's rules) are in
``docs/protocol.md``; the golden vectors in ``data/protocol/golden_vectors.json`` pin them for the
Python link and the firmware alike. In short: ``$`` id(2 hex) seq(4 hex) type payload ``*``
CRC-16/CCITT-FALSE(4 hex) ``\\n``; the move payload is the paper's digit string
``linear(4) rotation(4) standby(3) pwm(3) mode(1) moves(1-16)``, Figure 15's sample being
``20700900250255112`` (the paper's print drops one ``5`` of PWM 255); move codes ``0`` stop,
``1`` forward, ``2`` turn left, ``3`` turn right, ``4`` backward, ``5`` strafe left, ``6`` strafe
right. ``M`` and ``S`` carry the robot's *session* (4 hex, a boot counter the robot keeps in EEPROM
and reports in its status) before their payload: a robot executes them only if the session is its
current one (else ``N S``) and the sequence is newer than the last executed one (mod 65536, half
window; else ``A D``), so a retry never moves it twice and a frame from before a reset never runs
again (:func:`verdict`).
"""
from __future__ import annotations

from dataclasses import dataclass

START, SEP, END = b"$", b"*", b"\n"
MAX_FRAME = 64
STATUS_LEN = 38                  # state, seq-known flag, last seq, session, 3 x odometry, rejected
SESSION_LEN = 4                  # hex digits of the session at the head of M and S payloads

MOVE_CODES = {"stop": 0, "forward": 1, "turn_left": 2, "turn_right": 3, "backward": 4,
              "strafe_left": 5, "strafe_right": 6}
MOVE_NAMES = {v: k for k, v in MOVE_CODES.items()}
LINEAR_MOVES = ("forward", "backward", "strafe_left", "strafe_right")
TURN_MOVES = ("turn_left", "turn_right")

HOST_TYPES = "MSQ"
ROBOT_TYPES = "ANR"
ACK_EXECUTED, ACK_DUPLICATE = "E", "D"
NACK_CRC, NACK_FORMAT, NACK_BUSY, NACK_SESSION = "C", "F", "B", "S"
NACK_REASONS = {NACK_CRC: "bad CRC", NACK_FORMAT: "bad format or field", NACK_BUSY: "busy: a move is running",
                NACK_SESSION: "wrong session: the robot restarted, or the host has not read its status"}
STATES = {"I": "idle", "M": "moving", "W": "watchdog"}
MODE_CONTINUOUS, MODE_DISCRETE = 0, 1


class ProtocolError(ValueError):
    """A frame or packet that is not valid; ``reason`` is one of "crc", "format", "length", "field"."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (check value 0x29B1 for b"123456789")."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


# ----------------------------------------------------------------------------- the paper's packet
@dataclass(frozen=True)
class MovePacket:
    """Figure 14's packet. ``moves`` are names from :data:`MOVE_CODES`."""
    linear: int
    rotation: int
    standby_ms: int
    pwm: int
    mode: int
    moves: tuple

    def __post_init__(self):
        for name, v, hi in (("linear", self.linear, 9999), ("rotation", self.rotation, 9999),
                            ("standby_ms", self.standby_ms, 999), ("pwm", self.pwm, 255)):
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= hi:
                raise ProtocolError("field", f"{name} must be an integer 0..{hi}, got {v!r}")
        if self.mode not in (MODE_CONTINUOUS, MODE_DISCRETE):
            raise ProtocolError("field", f"mode must be 0 (continuous) or 1 (discrete), got {self.mode!r}")
        moves = tuple(self.moves)
        if not 1 <= len(moves) <= 16:
            raise ProtocolError("field", f"a packet holds 1 to 16 moves, got {len(moves)}")
        bad = [m for m in moves if m not in MOVE_CODES]
        if bad:
            raise ProtocolError("field", f"unknown move {bad[0]!r}; moves are {sorted(MOVE_CODES)}")
        object.__setattr__(self, "moves", moves)

    def encode(self) -> str:
        return (f"{self.linear:04d}{self.rotation:04d}{self.standby_ms:03d}{self.pwm:03d}{self.mode:d}"
                + "".join(str(MOVE_CODES[m]) for m in self.moves))

    @classmethod
    def decode(cls, digits: str) -> MovePacket:
        if not (16 <= len(digits) <= 31 and digits.isascii() and digits.isdigit()):
            raise ProtocolError("format", f"a move packet is 16-31 decimal digits, got {digits!r}")
        codes = [int(c) for c in digits[15:]]
        bad = [c for c in codes if c not in MOVE_NAMES]
        if bad:
            raise ProtocolError("field", f"unknown move code {bad[0]} in {digits!r}")
        return cls(int(digits[0:4]), int(digits[4:8]), int(digits[8:11]), int(digits[11:14]), int(digits[14]),
                   tuple(MOVE_NAMES[c] for c in codes))


@dataclass(frozen=True)
class Status:
    """The robot's answer to a status query."""
    state: str               # "I" idle, "M" moving, "W" stopped by the watchdog
    seq_known: bool
    last_seq: int
    linear: int              # odometry, encoder counts: forward +
    lateral: int             # right +
    rotation: int            # clockwise +
    rejected: int            # frames rejected since reset (mod 65536)
    session: int = 0         # the robot's boot session: M and S must carry it

    @property
    def moving(self) -> bool:
        return self.state == "M"

    def encode(self) -> str:
        def i32(v):
            return f"{v & 0xFFFFFFFF:08X}"
        return (f"{self.state}{int(self.seq_known)}{self.last_seq & 0xFFFF:04X}{self.session & 0xFFFF:04X}"
                f"{i32(self.linear)}{i32(self.lateral)}{i32(self.rotation)}{self.rejected & 0xFFFF:04X}")

    @classmethod
    def decode(cls, s: str) -> Status:
        if len(s) != STATUS_LEN or s[0] not in STATES or s[1] not in "01" or not _is_hex(s[2:]):
            raise ProtocolError("format", f"a status payload is {STATUS_LEN} bytes (state, flag, 36 hex), got {s!r}")

        def i32(h):
            v = int(h, 16)
            return v - (1 << 32) if v & 0x80000000 else v
        return cls(s[0], s[1] == "1", int(s[2:6], 16), i32(s[10:18]), i32(s[18:26]), i32(s[26:34]),
                   int(s[34:38], 16), int(s[6:10], 16))


# ----------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class Frame:
    robot_id: int
    seq: int
    type: str
    payload: str = ""

    def encode(self) -> bytes:
        if not 0 <= self.robot_id <= 0xFF:
            raise ProtocolError("field", f"robot id must be 0..255, got {self.robot_id!r}")
        if not 0 <= self.seq <= 0xFFFF:
            raise ProtocolError("field", f"sequence must be 0..65535, got {self.seq!r}")
        if self.type not in HOST_TYPES + ROBOT_TYPES:
            raise ProtocolError("field", f"frame type must be one of {HOST_TYPES + ROBOT_TYPES!r}, got {self.type!r}")
        body = f"{self.robot_id:02X}{self.seq:04X}{self.type}{self.payload}".encode("ascii")
        out = START + body + SEP + f"{crc16(body):04X}".encode() + END
        if len(out) > MAX_FRAME:
            raise ProtocolError("length", f"frame of {len(out)} bytes exceeds {MAX_FRAME}")
        return out

    # typed views
    @property
    def session(self) -> int:
        """The session an M or S frame carries (the first 4 payload bytes)."""
        if self.type not in "MS":
            raise ProtocolError("field", f"a {self.type} frame carries no session")
        h = self.payload[:SESSION_LEN]
        if len(h) != SESSION_LEN or not _is_hex(h):
            raise ProtocolError("format", f"an {self.type} payload starts with the session (4 hex), got {self.payload!r}")
        return int(h, 16)

    def move(self) -> MovePacket:
        _ = self.session                                       # the session field must be there
        return MovePacket.decode(self.payload[SESSION_LEN:])

    def status(self) -> Status:
        return Status.decode(self.payload)


def _is_hex(s: str) -> bool:
    return all(c in "0123456789ABCDEF" for c in s)


def parse_header(line: bytes) -> tuple[int, int, str] | None:
    """(id, seq, type) of a frame line if those bytes are readable (CRC not checked), else None."""
    if len(line) < 8 or line[:1] != START:
        return None
    h = line[1:8].decode("ascii", "replace")
    if not _is_hex(h[:6]) or h[6] not in HOST_TYPES + ROBOT_TYPES:
        return None
    return int(h[:2], 16), int(h[2:6], 16), h[6]


def decode(line: bytes) -> Frame:
    """Decode one frame, ``$...*CRC`` with or without the trailing newline. Raises ProtocolError."""
    if line.endswith(END):
        line = line[:-1]
    if len(line) + 1 > MAX_FRAME:
        raise ProtocolError("length", f"frame of {len(line) + 1} bytes exceeds {MAX_FRAME}")
    if any(b < 0x20 or b > 0x7E for b in line):
        raise ProtocolError("format", f"frame holds a byte outside printable ASCII: {line!r}")
    if line[:1] != START or len(line) < 13 or line[-5:-4] != SEP:
        raise ProtocolError("format", f"not a frame ($ id seq type payload * crc): {line!r}")
    body, crc_hex = line[1:-5], line[-4:].decode()
    if not _is_hex(crc_hex):
        raise ProtocolError("format", f"CRC field {crc_hex!r} is not 4 upper-case hex digits")
    if crc16(body) != int(crc_hex, 16):
        raise ProtocolError("crc", f"CRC mismatch: frame says {crc_hex}, bytes give {crc16(body):04X}")
    hdr = parse_header(line)
    if hdr is None:
        raise ProtocolError("format", f"bad id, sequence or type in {line!r}")
    rid, seq, typ = hdr
    payload = body[7:].decode()
    f = Frame(rid, seq, typ, payload)
    # payload shape per type
    if typ == "M":
        f.move()
    elif typ == "S" and (len(payload) != SESSION_LEN or not _is_hex(payload)):
        raise ProtocolError("format", f"a stop carries the session (4 hex) and nothing else, got {payload!r}")
    elif typ == "Q" and payload:
        raise ProtocolError("format", f"a Q frame carries no payload, got {payload!r}")
    elif typ == "A" and payload not in (ACK_EXECUTED, ACK_DUPLICATE):
        raise ProtocolError("format", f"ack payload must be E or D, got {payload!r}")
    elif typ == "N" and payload not in NACK_REASONS:
        raise ProtocolError("format", f"nack payload must be one of {''.join(NACK_REASONS)}, got {payload!r}")
    elif typ == "R":
        f.status()
    return f


class FrameReader:
    """Splits a byte stream into frame lines: discards bytes before ``$``, restarts at each ``$``,
    drops lines longer than :data:`MAX_FRAME`. ``feed`` returns the complete lines (with ``\\n``)
    and counts what it dropped in ``dropped``."""

    def __init__(self):
        self.buf = bytearray()
        self.dropped = 0
        self._in_frame = False

    def feed(self, data: bytes) -> list[bytes]:
        out = []
        for b in data:
            c = bytes((b,))
            if c == START:
                if self._in_frame and self.buf:
                    self.dropped += 1            # truncated frame: a new one started
                self.buf = bytearray(c)
                self._in_frame = True
            elif not self._in_frame:
                continue
            elif c == END:
                self.buf += c
                out.append(bytes(self.buf))
                self.buf = bytearray()
                self._in_frame = False
            else:
                self.buf += c
                if len(self.buf) >= MAX_FRAME:
                    self.dropped += 1
                    self.buf = bytearray()
                    self._in_frame = False
        return out


def is_newer(seq: int, last: int) -> bool:
    """The exactly-once rule: ``seq`` is newer than ``last`` (mod 65536, half window)."""
    return 0 < ((seq - last) & 0xFFFF) < 0x8000


def verdict(session: int, seq_known: bool, last_seq: int, frame_session: int, seq: int) -> str:
    """What a robot in ``session`` (last executed ``last_seq`` if ``seq_known``) does with an M or S
    frame: ``"S"`` refuse it (N S: another session, e.g. sent before a reset), ``"D"`` acknowledge it
    as a duplicate without executing it (A D), ``"E"`` execute it (A E; a move may still be refused
    N B while one runs). The first command of a session may carry any sequence."""
    if frame_session != session:
        return NACK_SESSION
    if seq_known and not is_newer(seq, last_seq):
        return ACK_DUPLICATE
    return ACK_EXECUTED


def move_payload(session: int, packet: MovePacket) -> str:
    return f"{session & 0xFFFF:04X}{packet.encode()}"


def stop_payload(session: int) -> str:
    return f"{session & 0xFFFF:04X}"


def move_frame(robot_id: int, seq: int, session: int, packet: MovePacket) -> bytes:
    return Frame(robot_id, seq, "M", move_payload(session, packet)).encode()
