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

Protocol version 2 (:data:`VERSION`) adds what several robots on one channel need: every reply
(``A``, ``N``, ``R``) echoes the CRC of the request it answers (:attr:`Frame.echo`), so a reply is
bound to one frame, not only to an id and a sequence; the broadcast id ``FF`` carries only the
emergency stop ``X`` (every robot stops and latches, no reply; a robot refuses moves ``N X`` until
a stop of its own releases it) and the configuration command ``C``, which sets a robot's id in its
EEPROM, addressed by the robot's serial, in two steps (prepare, then a commit that carries the
prepare's CRC: :func:`config_payload`).
"""
from __future__ import annotations

from dataclasses import dataclass

VERSION = 2                      # 1: replies matched by id and sequence only; 2: echo, X, C (docs/protocol.md)
START, SEP, END = b"$", b"*", b"\n"
MAX_FRAME = 64
STATUS_LEN = 38                  # state, seq-known flag, last seq, session, 3 x odometry, rejected
SESSION_LEN = 4                  # hex digits of the session at the head of M and S payloads
ECHO_LEN = 4                     # hex digits of the request's CRC at the head of every reply
BROADCAST = 0xFF                 # the id of the emergency stop and the configuration command
DEFAULT_ID = 0x01                # the id of a robot whose EEPROM holds none (never configured)
CONFIG_MAGIC = "HSPID"           # in every configuration payload: a stray frame does not carry it
CONFIG_PREPARE, CONFIG_COMMIT = "P", "C"
CONFIG_PREPARE_LEN = 16          # step, magic, serial (8 hex), new id (2 hex)
CONFIG_COMMIT_LEN = 20           # the same and the CRC of the prepare frame (4 hex)

MOVE_CODES = {"stop": 0, "forward": 1, "turn_left": 2, "turn_right": 3, "backward": 4,
              "strafe_left": 5, "strafe_right": 6}
MOVE_NAMES = {v: k for k, v in MOVE_CODES.items()}
LINEAR_MOVES = ("forward", "backward", "strafe_left", "strafe_right")
TURN_MOVES = ("turn_left", "turn_right")

HOST_TYPES = "MSQXC"              # move, stop, query, emergency stop (broadcast), configuration (broadcast)
ROBOT_TYPES = "ANR"
ACK_EXECUTED, ACK_DUPLICATE = "E", "D"
NACK_CRC, NACK_FORMAT, NACK_BUSY, NACK_SESSION, NACK_ESTOP = "C", "F", "B", "S", "X"
NACK_REASONS = {NACK_CRC: "bad CRC", NACK_FORMAT: "bad format or field", NACK_BUSY: "busy: a move is running",
                NACK_SESSION: "wrong session: the robot restarted, or the host has not read its status",
                NACK_ESTOP: "emergency stop latched: a stop to this robot releases it"}
STATES = {"I": "idle", "M": "moving", "W": "watchdog", "X": "emergency stop"}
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
    """One frame. A reply (``A``, ``N``, ``R``) carries ``echo``, the CRC of the request it answers,
    on the wire ahead of ``payload``; a host frame carries none (``echo`` None)."""
    robot_id: int
    seq: int
    type: str
    payload: str = ""
    echo: int | None = None

    def encode(self) -> bytes:
        if not 0 <= self.robot_id <= 0xFF:
            raise ProtocolError("field", f"robot id must be 0..255, got {self.robot_id!r}")
        if not 0 <= self.seq <= 0xFFFF:
            raise ProtocolError("field", f"sequence must be 0..65535, got {self.seq!r}")
        if self.type not in HOST_TYPES + ROBOT_TYPES:
            raise ProtocolError("field", f"frame type must be one of {HOST_TYPES + ROBOT_TYPES!r}, got {self.type!r}")
        if self.type in ROBOT_TYPES:
            if not isinstance(self.echo, int) or not 0 <= self.echo <= 0xFFFF:
                raise ProtocolError("field", f"a {self.type} reply must echo its request's CRC (0..65535), got {self.echo!r}")
            echo = f"{self.echo:04X}"
        elif self.echo is not None:
            raise ProtocolError("field", f"a {self.type} frame is a request: it carries no echo, got {self.echo!r}")
        else:
            echo = ""
        body = f"{self.robot_id:02X}{self.seq:04X}{self.type}{echo}{self.payload}".encode("ascii")
        out = START + body + SEP + f"{crc16(body):04X}".encode() + END
        if len(out) > MAX_FRAME:
            raise ProtocolError("length", f"frame of {len(out)} bytes exceeds {MAX_FRAME}")
        return out

    @property
    def crc(self) -> int:
        """The CRC this frame carries on the wire (what a reply to it echoes)."""
        return int(self.encode()[-5:-1], 16)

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


def crc_field(line: bytes) -> int | None:
    """The CRC field of a frame line (``*`` and 4 upper-case hex digits at its end, newline or not),
    whatever its body holds; None when the line does not end so. A robot echoes it in the NACK of a
    frame it rejects, so the NACK, too, names the frame it answers."""
    if line.endswith(END):
        line = line[:-1]
    if len(line) < 5 or line[-5:-4] != SEP or not _is_hex(line[-4:].decode("ascii", "replace")):
        return None
    return int(line[-4:], 16)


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
    echo = None
    if typ in ROBOT_TYPES:
        if len(payload) < ECHO_LEN or not _is_hex(payload[:ECHO_LEN]):
            raise ProtocolError("format", f"a {typ} reply starts with the echo of its request's CRC (4 hex), got {payload!r}")
        echo, payload = int(payload[:ECHO_LEN], 16), payload[ECHO_LEN:]
    f = Frame(rid, seq, typ, payload, echo)
    # payload shape per type; the broadcast id carries only X and C, and X and C only that id
    if (rid == BROADCAST) != (typ in "XC") and typ in HOST_TYPES:
        raise ProtocolError("field", f"a {typ} frame to id {rid:02X}: only X and C go to the broadcast id {BROADCAST:02X}, "
                                     "and they only to it")
    if typ == "M":
        f.move()
    elif typ == "S" and (len(payload) != SESSION_LEN or not _is_hex(payload)):
        raise ProtocolError("format", f"a stop carries the session (4 hex) and nothing else, got {payload!r}")
    elif typ in "QX" and payload:
        raise ProtocolError("format", f"a {typ} frame carries no payload, got {payload!r}")
    elif typ == "C":
        parse_config(payload)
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


def stop_frame(robot_id: int, seq: int, session: int) -> bytes:
    return Frame(robot_id, seq, "S", stop_payload(session)).encode()


def estop_frame(seq: int) -> bytes:
    """The emergency stop of every robot: id :data:`BROADCAST`, no payload, no reply."""
    return Frame(BROADCAST, seq, "X").encode()


def reply_frame(robot_id: int, request: Frame | bytes, typ: str, payload: str) -> bytes:
    """The reply of robot ``robot_id`` to ``request`` (a decoded frame, or the raw line of one that
    failed decoding but whose header and CRC field are readable): its sequence, its CRC echoed."""
    if isinstance(request, Frame):
        seq, echo = request.seq, request.crc
    else:
        hdr, echo_or_none = parse_header(request), crc_field(request)
        if hdr is None or echo_or_none is None:
            raise ProtocolError("format", f"cannot answer {request!r}: its header or CRC field is unreadable")
        seq, echo = hdr[1], echo_or_none
    return Frame(robot_id, seq, typ, payload, echo).encode()


@dataclass(frozen=True)
class Config:
    """A configuration payload: ``step`` P (prepare) or C (commit), the addressed robot's ``serial``
    (32 bit), the ``new_id`` (1..254) and, in a commit, ``prepare_crc``: the CRC of the prepare frame
    the commit confirms."""
    step: str
    serial: int
    new_id: int
    prepare_crc: int | None = None


def parse_config(payload: str) -> Config:
    n = len(payload)
    if not (payload[:1] == CONFIG_PREPARE and n == CONFIG_PREPARE_LEN or payload[:1] == CONFIG_COMMIT and n == CONFIG_COMMIT_LEN):
        raise ProtocolError("format", f"a configuration payload is P or C, {CONFIG_MAGIC}, serial, id (and in a commit the "
                                      f"prepare's CRC): {CONFIG_PREPARE_LEN} or {CONFIG_COMMIT_LEN} bytes, got {payload!r}")
    if payload[1:6] != CONFIG_MAGIC or not _is_hex(payload[6:]):
        raise ProtocolError("format", f"a configuration payload carries {CONFIG_MAGIC} and then hex digits, got {payload!r}")
    new_id = int(payload[14:16], 16)
    if not 1 <= new_id <= 0xFE:
        raise ProtocolError("field", f"a robot id is 01..FE (FF is the broadcast id), got {new_id:02X}")
    return Config(payload[0], int(payload[6:14], 16), new_id, int(payload[16:20], 16) if n == CONFIG_COMMIT_LEN else None)


def config_payload(serial: int, new_id: int, prepare_crc: int | None = None) -> str:
    """The payload of a configuration prepare (``prepare_crc`` None) or of its commit."""
    if not 0 <= serial <= 0xFFFFFFFF:
        raise ProtocolError("field", f"a serial is 32 bits, got {serial!r}")
    if not 1 <= new_id <= 0xFE:
        raise ProtocolError("field", f"a robot id is 1..254 (255 is the broadcast id), got {new_id!r}")
    step = CONFIG_PREPARE if prepare_crc is None else CONFIG_COMMIT
    tail = "" if prepare_crc is None else f"{prepare_crc & 0xFFFF:04X}"
    return f"{step}{CONFIG_MAGIC}{serial:08X}{new_id:02X}{tail}"
