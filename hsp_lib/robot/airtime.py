"""LoRa time on air at the kit's radio settings, and what the shared channel gives each robot.

:func:`lora_airtime_s` is the Semtech SX1276/77/78 datasheet's time-on-air formula (section
4.1.1.6): symbol time ``2**SF / BW``; preamble ``(n_preamble + 4.25)`` symbols; payload
``8 + max(ceil((8 PL - 4 SF + 28 + 16 CRC - 20 IH) / (4 (SF - 2 DE))) (CR + 4), 0)`` symbols,
with ``IH`` 1 for an implicit header and ``DE`` the low-data-rate optimisation (on when a symbol
lasts more than 16 ms). The firmware's settings (firmware/common/sx1278.h) are the defaults: SF7,
250 kHz, CR 4/5, preamble 8, explicit header, CRC on; the simavr harness's radio model uses the
same formula.

:func:`exchange_s` is one polled exchange on the channel (request, the robot's turnaround, reply)
and :func:`budget` the table of ``docs/protocol.md``: per robot, how many move-and-status rounds a
second the channel allows when the RF controller polls ``n`` robots in turn, with the channel
alone and through the kit's host (stop-and-wait over the 57600-baud UART).
"""
from __future__ import annotations

import math

from . import protocol as P

BANDWIDTHS_HZ = (7.8e3, 10.4e3, 15.6e3, 20.8e3, 31.25e3, 41.7e3, 62.5e3, 125e3, 250e3, 500e3)
UART_BAUD = 57600
UART_BITS_PER_BYTE = 10               # 8N1: start, 8 data, stop
TURNAROUND_S = 0.002                  # a robot from RxDone to the start of its reply (main loop + SPI)
CONTROLLER_GAP_S = 0.001              # the controller from a reply to its next transmission

# bytes on air of the kit's frames (the whole frame line, newline included)
_BASE = 1 + 2 + 4 + 1 + 1 + 4 + 1     # '$' id seq type '*' crc '\n'
QUERY_BYTES = _BASE                                               # Q
STATUS_BYTES = _BASE + P.ECHO_LEN + P.STATUS_LEN                  # R
ACK_BYTES = _BASE + P.ECHO_LEN + 1                                # A, N
STOP_BYTES = _BASE + P.SESSION_LEN                                # S


def move_bytes(n_moves: int = 2) -> int:
    """An M frame of ``n_moves`` moves (session, the paper's 15 digits, one digit a move)."""
    if not 1 <= n_moves <= 16:
        raise ValueError(f"a move packet holds 1 to 16 moves, got {n_moves!r}")
    return _BASE + P.SESSION_LEN + 15 + n_moves


def lora_airtime_s(payload_bytes: int, sf: int = 7, bw_hz: float = 250e3, cr: int = 1, preamble: int = 8,
                   explicit_header: bool = True, crc: bool = True, low_dr_opt: bool | None = None) -> float:
    """Time on air in seconds of one LoRa packet of ``payload_bytes`` (``cr`` 1..4 is 4/5..4/8;
    ``low_dr_opt`` None: on when a symbol lasts more than 16 ms, as the datasheet advises)."""
    if not 0 <= payload_bytes <= 255:
        raise ValueError(f"a LoRa payload is 0..255 bytes, got {payload_bytes!r}")
    if not 6 <= sf <= 12 or not 1 <= cr <= 4 or bw_hz <= 0 or preamble < 6:
        raise ValueError(f"SF 6..12, CR 1..4, bandwidth > 0 and preamble >= 6 symbols, got SF{sf} CR{cr} "
                         f"BW {bw_hz} preamble {preamble}")
    t_sym = 2 ** sf / bw_hz
    de = (t_sym > 0.016) if low_dr_opt is None else bool(low_dr_opt)
    num = 8 * payload_bytes - 4 * sf + 28 + 16 * int(crc) - 20 * int(not explicit_header)
    n_payload = 8 + max(math.ceil(num / (4 * (sf - 2 * int(de)))) * (cr + 4), 0)
    return (preamble + 4.25) * t_sym + n_payload * t_sym


def uart_s(n_bytes: int, baud: int = UART_BAUD) -> float:
    return n_bytes * UART_BITS_PER_BYTE / baud


def exchange_s(request_bytes: int, reply_bytes: int, *, via_host: bool = False, **radio) -> float:
    """One polled exchange: the request on air, the robot's turnaround, the reply on air, the
    controller's gap; ``via_host`` adds both UART transfers (the host sends the next frame only
    after it has read the reply)."""
    t = (lora_airtime_s(request_bytes, **radio) + TURNAROUND_S + lora_airtime_s(reply_bytes, **radio)
         + CONTROLLER_GAP_S)
    if via_host:
        t += uart_s(request_bytes) + uart_s(reply_bytes)
    return t


def budget(robots=(1, 2, 3, 4, 10), n_moves: int = 2, **radio) -> list[dict]:
    """Per number of robots: the airtime of a move frame and its ACK and of a query and its status
    reply (ms), one polling round (every robot one move and one status) in ms, and the rounds a
    second each robot gets, on the channel alone and through the kit's host."""
    m, q = move_bytes(n_moves), QUERY_BYTES
    pair = exchange_s(m, ACK_BYTES, **radio) + exchange_s(q, STATUS_BYTES, **radio)
    pair_host = (exchange_s(m, ACK_BYTES, via_host=True, **radio)
                 + exchange_s(q, STATUS_BYTES, via_host=True, **radio))
    rows = []
    for n in robots:
        rows.append({"robots": n,
                     "move_ms": 1e3 * lora_airtime_s(m, **radio), "ack_ms": 1e3 * lora_airtime_s(ACK_BYTES, **radio),
                     "query_ms": 1e3 * lora_airtime_s(q, **radio),
                     "status_ms": 1e3 * lora_airtime_s(STATUS_BYTES, **radio),
                     "round_ms": 1e3 * n * pair, "per_robot_hz": 1 / (n * pair),
                     "round_host_ms": 1e3 * n * pair_host, "per_robot_host_hz": 1 / (n * pair_host)})
    return rows


def budget_markdown(rows: list[dict]) -> str:
    """The table of :func:`budget` as Markdown (docs/protocol.md prints it)."""
    head = ("| robots | M (35 B) | A (19 B) | Q (14 B) | R (56 B) | round, channel | per robot, channel "
            "| round, via host | per robot, via host |\n|---|---|---|---|---|---|---|---|---|\n")
    return head + "".join(
        f"| {r['robots']} | {r['move_ms']:.1f} ms | {r['ack_ms']:.1f} ms | {r['query_ms']:.1f} ms | "
        f"{r['status_ms']:.1f} ms | {r['round_ms']:.0f} ms | {r['per_robot_hz']:.2f} /s | {r['round_host_ms']:.0f} ms | "
        f"{r['per_robot_host_hz']:.2f} /s |\n" for r in rows)


if __name__ == "__main__":
    print(budget_markdown(budget()), end="")
