"""Hostile traffic against the robot link: the firmware under simavr and the simulated robot (issue 11).

    python bench/hostile_link.py [--runs 5] [--targets firmware,sim] [--flood-s 0.5]

Each run, against a fresh robot: host A opens the link and starts a long move; a flood of hostile
traffic (noise, other robots' frames, bad-CRC and truncated frames of the robot's own id, over-long
lines, queries) goes down the same line at full rate for ``--flood-s`` seconds of line time; host A
goes away without stopping; host B opens the port (reading the status) and stops the robot; B
starts a long move and the robot is reset mid-move (the harness's reset pin / SIGUSR1); the move
frame captured before the reset is replayed byte for byte; B's next move must be refused as from
an old session (``RobotRestarted``); B then drives a 300-count move to its end ("reached") and
closes the link (a stop). Counted from the robots' own truth (the harness's motor duties and
resets; the simulated robot's pose file and report), not from what the link believed:

- ``reached``: the final 300-count move ran to its count;
- ``executed_twice``: a replayed or re-sent command that set the motors going again, or (simulated
  robot) a (session, sequence) executed more than once;
- ``stops_not_honoured``: a stop after which the robot was still moving;
- ``resets``: resets nobody asked for (the flood must not cause any).

Goal: 0 for the last three. The firmware is built into a temporary folder (needs gcc-avr, avr-libc,
simavr, libsimavr-dev, libelf-dev).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hsp_lib.robot import protocol as P  # noqa: E402
from hsp_lib.robot.link import RobotLink, RobotRestarted  # noqa: E402
from hsp_lib.robot.simrobot import SimParams, SimRobotProcess  # noqa: E402

LONG = 6000                  # counts: seconds of motion on either robot
REACH = 300


def flood(n_bytes: int, rng: random.Random, seq0: int) -> bytes:
    """Hostile traffic of about n_bytes: every kind of junk, and valid queries, back to back."""
    out = bytearray()
    k = 0
    while len(out) < n_bytes:
        q = P.Frame(1, (seq0 + k) & 0xFFFF, "Q").encode()
        noise = bytes(rng.choice(b"0123456789ABCDEF*\nxyz \x00\xff") for _ in range(rng.randint(5, 40)))
        parts = [noise, P.Frame(2, k, "M", "0000" + "00200000000255111").encode(), q,
                 q[:-2] + (b"1" if q[-2:-1] == b"0" else b"0") + b"\n", q[:9] + b"\n", b"$" + b"7" * 70 + b"\n"]
        rng.shuffle(parts)
        out += b"".join(parts)
        k += 1
    return bytes(out)


class FirmwareTarget:
    """The robot image under firmware/build/hsp_sim; truth from the harness's `s` command."""
    name = "firmware (simavr)"

    def __init__(self, build: Path):
        self.proc = subprocess.Popen([str(build / "hsp_sim"), str(build / "robot.elf")], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, bufsize=1)
        self.port = json.loads(self._line())["port"]
        self.forced = 0

    def _line(self):
        r, _, _ = select.select([self.proc.stdout], [], [], 10)
        if not r:
            raise RuntimeError("hsp_sim did not answer")
        return self.proc.stdout.readline()

    def cmd(self, c):
        self.proc.stdin.write(c + "\n")
        self.proc.stdin.flush()
        return json.loads(self._line())

    def moving(self) -> bool:
        return any(self.cmd("s")["duty"])

    def reset(self):
        self.forced += 1
        self.cmd("reset")

    def finish(self) -> tuple[int, int]:
        """(resets nobody asked for, commands executed twice by the robot's own record); ends it."""
        unforced = self.cmd("s")["resets"] - self.forced
        self.cmd("q")
        self.proc.wait(5)
        return unforced, 0                               # no record on the chip: the replay checks count it


class SimTarget:
    """The simulated robot process; truth from its pose file and its final report."""
    name = "simulated robot"

    def __init__(self, seed: int):
        self.proc = SimRobotProcess(SimParams(seed=seed, time_scale=1.0, session=-1))
        self.port = self.proc.port
        self.forced = 0
        self.report = None

    def moving(self) -> bool:
        time.sleep(0.03)                                 # the pose file is published each loop (5 ms)
        return bool(self.proc.pose()["moving"])

    def reset(self):
        self.forced += 1
        self.proc.reset()

    def finish(self) -> tuple[int, int]:
        rep = self.proc.stop()
        keys = [(e["session"], e["seq"]) for e in rep["executed"]]
        return rep["counts"]["resets"] - self.forced, len(keys) - len(set(keys))


def one_run(target, rng, flood_s: float, tally: dict):
    fast = dict(reply_timeout_s=0.25, retries=10, seed=rng.randrange(1 << 30))
    a = RobotLink(target.port, **fast)
    a.move(["forward"], linear=LONG, standby_ms=0)
    data = flood(int(5760 * flood_s), rng, 0x5000)
    a.port.write(data)                                   # the hostile traffic, on the same line
    a.port.flush()
    t_end = time.monotonic() + flood_s * 1.5 + 1.0
    while time.monotonic() < t_end:                      # the replies drain away unread by any host
        a.port.read(a.port.in_waiting or 1)
    tally["flood_bytes"] += len(data)
    a.port.close()                                       # host A goes away without a stop
    b = RobotLink(target.port, **fast)                   # host B: reads the status first
    b.stop()
    tally["stops"] += 1
    tally["stops_not_honoured"] += int(target.moving())
    ack = b.move(["forward"], linear=LONG, standby_ms=0)
    captured = P.move_frame(1, ack.seq, b.session, P.MovePacket(LONG, 0, 0, 255, 1, ("forward",)))
    time.sleep(0.05)
    target.reset()                                       # mid-move
    time.sleep(0.15)
    b.port.write(captured)                               # the replay from the earlier session
    b.port.flush()
    time.sleep(0.15)
    tally["replays"] += 1
    tally["executed_twice"] += int(target.moving())
    try:
        b.move(["forward"], linear=LONG, standby_ms=0)   # the old session: must be refused
        tally["restart_missed"] += 1
    except RobotRestarted:
        pass
    b.move(["forward"], linear=REACH, standby_ms=0)
    st = b.wait_idle(poll_s=0.02, timeout_s=20)
    tally["reached"] += int(st.linear == REACH)
    stopped = b.close()
    tally["stops"] += 1
    tally["stops_not_honoured"] += int(target.moving() or not stopped)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--targets", default="firmware,sim")
    ap.add_argument("--flood-s", type=float, default=0.5, help="seconds of line time of hostile traffic per run")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rng = random.Random(a.seed)
    build = None
    if "firmware" in a.targets:
        build = Path(tempfile.mkdtemp(prefix="hsp-fw-"))
        subprocess.run(["make", "-C", str(ROOT / "firmware"), f"BUILD={build}", "avr", "sim"], check=True,
                       capture_output=True)
    results, bad = {}, False
    for which in a.targets.split(","):
        tally = dict(runs=0, reached=0, executed_twice=0, stops_not_honoured=0, resets=0, stops=0, replays=0,
                     restart_missed=0, flood_bytes=0, errors=0)
        t0 = time.perf_counter()
        for i in range(a.runs):
            target = FirmwareTarget(build) if which == "firmware" else SimTarget(a.seed * 1000 + i)
            try:
                one_run(target, rng, a.flood_s, tally)
            except Exception as e:                       # counted, never hidden
                tally["errors"] += 1
                print(f"{which} run {i}: {type(e).__name__}: {e}", file=sys.stderr)
            finally:
                unforced, twice = target.finish()
            tally["runs"] += 1
            tally["resets"] += unforced
            tally["executed_twice"] += twice
        tally["wall_s"] = round(time.perf_counter() - t0, 1)
        results[target.name] = tally
        bad |= bool(tally["executed_twice"] or tally["stops_not_honoured"] or tally["resets"] or tally["errors"]
                    or tally["restart_missed"] or tally["reached"] != tally["runs"])
    print(json.dumps({"runs_per_target": a.runs, "flood_s": a.flood_s, "results": results}, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    raise SystemExit(main())
