"""Writes golden_vectors.json next to this file: the frames both the Python link and the firmware must
produce and accept (or reject). Run ``python data/protocol/make_golden_vectors.py``; the test suite
checks the committed file against this script, and every CRC in it against ``binascii.crc_hqx``."""
from __future__ import annotations

import json
from pathlib import Path

from hsp_lib.robot.protocol import Frame, MovePacket, Status, config_payload, crc16, move_payload, stop_payload, verdict

packets = [
    ("figure15", MovePacket(2070, 900, 250, 255, 1, ("forward", "turn_left"))),
    ("turn_right_3deg_continuous", MovePacket(0, 30, 0, 200, 0, ("turn_right",))),
    ("all_seven_codes", MovePacket(1, 2, 3, 4, 1, ("stop", "forward", "turn_left", "turn_right", "backward",
                                                   "strafe_left", "strafe_right"))),
    ("sixteen_moves", MovePacket(9999, 9999, 999, 0, 1, ("forward",) * 16)),
]
# M and S carry the session (4 hex) first; a blank EEPROM's first boot is session 0000. Every reply
# echoes the CRC of the request it answers (protocol version 2): here the requests above it.
move15 = Frame(1, 1, "M", move_payload(0, packets[0][1]))
stop2 = Frame(1, 2, "S", stop_payload(0))
query = Frame(1, 0xFFFF, "Q")
prepare = Frame(0xFF, 0x0010, "C", config_payload(0x48530002, 0x02))
frames = [
    ("move_figure15", move15),
    ("move_strafe", Frame(0x2A, 0xBEEF, "M", move_payload(0xC0DE, MovePacket(345, 0, 100, 180, 1, ("strafe_right",))))),
    ("stop", stop2),
    ("stop_session_a5f0", Frame(1, 3, "S", stop_payload(0xA5F0))),
    ("query", query),
    ("estop_all", Frame(0xFF, 0x0042, "X")),
    ("config_prepare", prepare),
    ("config_commit", Frame(0xFF, 0x0011, "C", config_payload(0x48530002, 0x02, prepare.crc))),
    ("ack_executed", Frame(1, 1, "A", "E", move15.crc)),
    ("ack_duplicate", Frame(1, 1, "A", "D", move15.crc)),
    ("nack_crc", Frame(1, 7, "N", "C", 0x1234)),
    ("nack_busy", Frame(1, 8, "N", "B", 0xABCD)),
    ("nack_session", Frame(1, 9, "N", "S", 0x0000)),
    ("nack_estop", Frame(1, 1, "N", "X", move15.crc)),
    ("ack_config", Frame(1, 0x0010, "A", "E", prepare.crc)),
    ("status_idle", Frame(1, 3, "R", Status("I", True, 2, 2070, -345, -900, 3, 0).encode(), 0xFFFF)),
    ("status_after_reset", Frame(0xFE, 0xFFFF, "R", Status("I", False, 0, 0, 0, 0, 0, 0x0001).encode(), query.crc)),
    ("status_watchdog", Frame(1, 9, "R", Status("W", True, 0x8000, -1, 2**31 - 1, -(2**31), 0xFFFF,
                                                 0xFFFF).encode(), 0x0000)),
    ("status_estop", Frame(1, 4, "R", Status("X", True, 2, 10, 0, 0, 0, 0x0007).encode(), 0x5A5A)),
]
good = frames[0][1].encode()
lettered = next(f.encode() for _, f in frames if any(c in b"ABCDEF" for c in f.encode()[-5:-1]))   # a CRC with letters
rejects = [
    ("crc_flipped_digit", good.replace(b"2070", b"2071"), "crc"),
    ("crc_lower_case_hex", lettered[:-5] + lettered[-5:-1].lower() + b"\n", "format"),
    ("no_start", good[1:], "format"),
    ("no_separator", good[:-6] + good[-5:], "format"),
    ("non_printable", good[:5] + b"\x01" + good[6:], "format"),
    ("too_long", b"$" + b"0" * 70 + b"\n", "length"),
    ("move_code_7", Frame(1, 1, "M", "0000" + "20700900250255117").encode(), "field"),
    ("move_short_packet", Frame(1, 1, "M", "0000" + "207009002502551").encode(), "format"),
    ("pwm_256", Frame(1, 1, "M", "0000" + "2070090025025611").encode(), "field"),
    ("mode_2", Frame(1, 1, "M", "0000" + "207009002502552" + "1").encode(), "field"),
    ("move_without_session", Frame(1, 1, "M", "20700900250255112").encode(), "format"),
    ("move_session_lower_hex", Frame(1, 1, "M", "00ab" + "20700900250255112").encode(), "format"),
    ("stop_without_session", Frame(1, 2, "S").encode(), "format"),
    ("stop_session_too_long", Frame(1, 2, "S", "000001").encode(), "format"),
    ("stop_session_not_hex", Frame(1, 2, "S", "00G0").encode(), "format"),
    ("query_with_payload", Frame(1, 2, "Q", "0000").encode(), "format"),
    ("bad_type", b"$0100014*" + f"{crc16(b'0100014'):04X}".encode() + b"\n", "format"),
    ("move_to_broadcast", Frame(0xFF, 1, "M", "0000" + "20700900250255112").encode(), "field"),
    ("stop_to_broadcast", Frame(0xFF, 1, "S", "0000").encode(), "field"),
    ("query_to_broadcast", Frame(0xFF, 1, "Q").encode(), "field"),
    ("estop_to_one_robot", Frame(1, 1, "X").encode(), "field"),
    ("estop_with_payload", Frame(0xFF, 1, "X", "0000").encode(), "format"),
    ("config_to_one_robot", Frame(1, 1, "C", config_payload(0x48530002, 2)).encode(), "field"),
    ("config_bad_magic", Frame(0xFF, 1, "C", config_payload(0x48530002, 2).replace("HSPID", "HSPIX")).encode(), "format"),
    ("config_id_broadcast", Frame(0xFF, 1, "C", config_payload(0x48530002, 2)[:-2] + "FF").encode(), "field"),
    ("config_id_zero", Frame(0xFF, 1, "C", config_payload(0x48530002, 2)[:-2] + "00").encode(), "field"),
    ("config_commit_short", Frame(0xFF, 1, "C", config_payload(0x48530002, 2, 0x1234)[:-1]).encode(), "format"),
    ("ack_without_echo", b"$010001AE*" + f"{crc16(b'010001AE'):04X}".encode() + b"\n", "format"),
    ("status_without_echo", b"$010001R" + Status("I", True, 2, 0, 0, 0, 0, 0).encode().encode() + b"*"
     + f"{crc16(b'010001R' + Status('I', True, 2, 0, 0, 0, 0, 0).encode().encode()):04X}".encode() + b"\n", "format"),
]
stream = (b"\x00\xffgarbage" + good[:10] + frames[2][1].encode() + b"noise*\n" + frames[3][1].encode()
          + b"$" + b"7" * 80 + frames[4][1].encode())
exactly_once = [(5, 6, True), (5, 5, False), (5, 4, False), (0xFFFF, 0, True), (0, 0x7FFF, True),
                (0, 0x8000, False), (0x8000, 0, False), (100, 99, False)]
# (robot session, seq known, last seq, frame session, frame seq): E execute, D duplicate, S wrong session
sessions = [(7, False, 0, 7, 0x1234), (7, False, 0, 6, 0x1234), (7, True, 5, 7, 6), (7, True, 5, 7, 5),
            (7, True, 5, 6, 6), (7, True, 5, 8, 6), (0, False, 0, 0xFFFF, 1), (0xFFFF, True, 0xFFFF, 0xFFFF, 0),
            (0x1234, True, 0x10, 0x1234, 0x10 + 0x8000)]

doc = {
    "about": "Golden vectors of the hsp-kit robot protocol (hsp_lib/robot/protocol.py, docs/protocol.md). "
             "Frames are ASCII; bytes_hex gives exact bytes where a vector is not printable.",
    "crc": {"algorithm": "CRC-16/CCITT-FALSE", "poly": "1021", "init": "FFFF", "check_input": "123456789",
            "check": f"{crc16(b'123456789'):04X}"},
    "packets": [{"name": n, "fields": {"linear": p.linear, "rotation": p.rotation, "standby_ms": p.standby_ms,
                                       "pwm": p.pwm, "mode": p.mode, "moves": list(p.moves)},
                 "digits": p.encode()} for n, p in packets],
    "version": 2,
    "frames": [{"name": n, "robot_id": f.robot_id, "seq": f.seq, "type": f.type, "payload": f.payload, "echo": f.echo,
                "bytes_hex": f.encode().hex(), "text": f.encode().decode()} for n, f in frames],
    "rejects": [{"name": n, "bytes_hex": b.hex(), "reason": r} for n, b, r in rejects],
    "stream": {"bytes_hex": stream.hex(), "frames": [frames[2][0], frames[3][0], frames[4][0]],
               "note": "a reader must yield exactly these frames (a truncated frame, noise and an over-long line dropped)"},
    "exactly_once": [{"last": a, "seq": b, "execute": e} for a, b, e in exactly_once],
    "sessions": [{"session": s, "seq_known": k, "last": la, "frame_session": fs, "seq": q,
                  "verdict": verdict(s, k, la, fs, q)} for s, k, la, fs, q in sessions],
}
if __name__ == "__main__":
    out = Path(__file__).with_name("golden_vectors.json")
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")
