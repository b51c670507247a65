"""Reliability of the fleet run on simulated robots under faults.

    python bench/fleet_reliability.py [--runs 100] [--time-scale 50] [--seed 0]

Run i drives ``1 + i % 3`` simulated robots (one simulator process, one pty, as behind one RF
controller), each from a random pose in a cell of its own to a target cell of its own, under the
reliability bench's faults (bench/live_reliability.py: 20 % of frames to a robot lost, 5 % corrupted,
25 % of replies lost, 5 % dropped and 5 % black camera frames), seen through notebook 06's hidden
real-rig camera and measured through the committed floor calibration (results/calibration/).
Every tenth run (i % 10 == 7) one robot dies (switched off: it hears and answers nothing) after its
second move; every tenth (i % 10 == 4) a hand is over one robot in half the frames.

It counts, from the host's event log and the simulator's own report: robots on their targets (of
the robots that did not die), collisions (samples of the simulator's true poses, every 10 ms, at
which two plates overlapped: goal 0), commands executed twice (a session and sequence executed
twice, or more moves executed than the host sent: goal 0), moves sent to a robot without a pose of
it accepted since its previous move (goal 0), stops the host reported confirmed that the simulator
did not execute (the simulator's robot neither latched by the emergency stop nor
stopped by a stop as its last command: goal 0), and the dead robot named by the run's error or its unconfirmed stop. The
cycle time is the lockstep step's wall time (every robot's action sent, the robots idle, every robot
measured and aligned), per number of robots, with the perception time per frame.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np
import torch

from hsp_lib.rl.training import load_model
from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.fleet_camera import TruthMonitor
from hsp_lib.robot.fleet_live import FleetLiveConfig, check_fleet_log, run_fleet_live, sim_fleet_params
from hsp_lib.robot.fleet_plan import GaveUp
from hsp_lib.robot.floorsetup import DEFAULT_CALIBRATION, DEFAULT_MODEL, live_floor
from hsp_lib.robot.link import LinkError
from hsp_lib.robot.session import PoseUnknown
from hsp_lib.vision.detector import load_detector
from hsp_lib.vision.rig import RIG

FAULTS = dict(p_loss=0.2, p_corrupt=0.05, p_ack_loss=0.25)
CAMERA = dict(p_drop=0.05, p_black=0.05)
DIE_AFTER_MOVES = 2


def in_view(cam, xy, radius_cm: float = RIG.robot_radius_cm + 3, margin_px: float = 4.0) -> bool:
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    px = cam.floor_to_px(np.column_stack([xy[0] + radius_cm * np.cos(t), xy[1] + radius_cm * np.sin(t)]))
    return bool(np.all((px > margin_px) & (px < np.array([RIG.image_w - 1, RIG.image_h - 1]) - margin_px)))


def draw(rng, n: int, cells: list) -> tuple[list, dict]:
    """``n`` starts (cm, in distinct cells, up to 6 cm off the centre, any heading) and distinct targets."""
    pick = rng.choice(len(cells), size=2 * n, replace=False)
    starts = []
    for k in pick[:n]:
        cx, cy = cells[k]
        starts.append((15.0 + 30 * cx + rng.uniform(-6, 6), 15.0 + 30 * cy + rng.uniform(-6, 6), rng.uniform(0, 360)))
    return starts, [cells[k] for k in pick[n:]]


def one_run(i: int, rng, net, cal, cam_model, det, cells, time_scale: float) -> dict:
    n = 1 + i % 3
    ids = list(range(1, n + 1))
    starts, tcells = draw(rng, n, cells)
    targets = dict(zip(ids, tcells))
    die = int(rng.integers(0, n)) if i % 10 == 7 else None
    hand = ids[int(rng.integers(0, n))] if i % 10 == 4 else None
    sim = sim_fleet_params(ids, starts, seed=1000 + 10 * i, time_scale=time_scale, **FAULTS)
    hold: dict = {}

    def on_start(run, proc):
        hold["monitor"] = TruthMonitor(proc.pose_files).start()
        if die is not None:
            def killer():
                while not hold.get("done"):
                    if sum(1 for e in list(run.events) if e["ev"] == "move" and e["robot"] == ids[die]) >= DIE_AFTER_MOVES:
                        proc.switch(die, False)
                        hold["died_at"] = time.monotonic()
                        return
                    time.sleep(0.005)
            threading.Thread(target=killer, daemon=True).start()

    err, summary, run, report = None, None, None, None
    cfg = FleetLiveConfig(max_steps=30)
    holder: dict = {}
    try:
        summary, run, report = run_fleet_live(robot_ids=ids, targets=targets, net=net, calibration=cal, detector=det,
                                              sim=sim, config=cfg, sim_camera={"camera_model": cam_model, "seed": i,
                                                                               "hand_robot": hand, **CAMERA},
                                              on_start=lambda r, p: (holder.setdefault("run", r), on_start(r, p)))
    except (LinkError, PoseUnknown, ValueError, RuntimeError) as e:
        err = e
    hold["done"] = True
    mon = hold.get("monitor")
    if mon is not None:
        mon.stop()
    run = run or holder.get("run")
    out = {"i": i, "n": n, "die": None if die is None else ids[die], "hand": hand, "error": None if err is None else str(err)[:200],
           "died": "died_at" in hold, "collisions": mon.collisions if mon else 0,
           "min_distance_cm": mon.min_distance_cm if mon else float("inf")}
    if run is None:
        out.update(outcome="setup failed", reached={}, blind=0, twice=0, false_stops=0)
        return out
    summ = run.summary()
    log = check_fleet_log(run.events)
    out["outcome"] = summ["outcome"] if err is None else f"failed ({type(err).__name__})"
    out["gave_up"] = isinstance(getattr(err, "gave_up", None), GaveUp)
    out["reached"] = {r: s["reached"] for r, s in summ["robots"].items()}
    out["blind"] = sum(log["blind_moves"].values())
    out["step_s"] = list(run.step_s)
    out["perception_ms"] = list(run.timings.get("fleet perception", []))
    out["failed_robot"] = run.failed_robot
    out["stops"] = dict(run.stops)
    twice = false_stops = 0
    report = report or run.sim_report or {"robots": []}
    for k, rb in enumerate(report.get("robots", [])):
        r = ids[k]
        keys = [(e["session"], e["seq"]) for e in rb["executed"]]
        moves_exec = sum(1 for e in rb["executed"] if e["type"] == "M")
        twice += (len(keys) - len(set(keys))) + max(0, moves_exec - log["moves"].get(str(r), 0))
        if run.stops.get(r) and not (rb["state"] == "X" or rb["last_command"] == "S"):    # neither latched nor stopped
            false_stops += 1
    out["twice"], out["false_stops"] = twice, false_stops
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--time-scale", type=float, default=50.0, help="simulated seconds per wall second")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.runs < 1:
        ap.error("--runs must be at least 1")
    torch.set_num_threads(1)
    cal, cam_model, reproj = live_floor(Calibration.load(DEFAULT_CALIBRATION), "floor", "hidden", 0, 8.0,
                                        where=str(DEFAULT_CALIBRATION))
    net, _ = load_model(DEFAULT_MODEL, size=16)
    det = load_detector()
    cells = [(x, y) for x in range(7) for y in range(5) if in_view(cam_model, (15.0 + 30 * x, 15.0 + 30 * y))]
    print(f"fleet reliability: {a.runs} runs, 1-3 robots, faults {FAULTS} and camera {CAMERA}, hidden camera "
          f"(floor calibration reprojects {reproj:.2f} px), {len(cells)} of 35 cells in view, time scale {a.time_scale}")
    rng = np.random.default_rng([a.seed, 2026])
    rows = []
    t0 = time.monotonic()
    for i in range(a.runs):
        r = one_run(i, rng, net, cal, cam_model, det, cells, a.time_scale)
        rows.append(r)
        tag = (" dies" if r["die"] else "") + (f" hand over {r['hand']}" if r["hand"] else "")
        print(f"run {i:3d}: {r['n']} robot(s){tag}: {r['outcome']}; reached {sum(r['reached'].values())}/{len(r['reached'])}"
              + (f"; {r['error'][:120]}" if r["error"] else ""), flush=True)
    wall = time.monotonic() - t0
    alive = [(r, ok) for row in rows for r, ok in row["reached"].items() if row["die"] is None or int(r) != row["die"]]
    print(f"\n== {a.runs} runs in {wall / 60:.1f} min ==")
    for n in (1, 2, 3):
        sub = [row for row in rows if row["n"] == n]
        per = [(r, ok) for row in sub for r, ok in row["reached"].items() if row["die"] is None or int(r) != row["die"]]
        steps = [s for row in sub for s in row.get("step_s", [])]
        perc = [s for row in sub for s in row.get("perception_ms", [])]
        print(f"{n} robot(s): {len(sub)} runs, robots on their targets {sum(ok for _, ok in per)}/{len(per)}"
              f" ({100 * np.mean([ok for _, ok in per]) if per else float('nan'):.1f} %); cycle (lockstep step) "
              f"mean {np.mean(steps) if steps else float('nan'):.2f} s, median {np.median(steps) if steps else float('nan'):.2f} s "
              f"({len(steps)} steps); perception {np.mean(perc) if perc else float('nan'):.0f} ms per frame")
    for rid in ("1", "2", "3"):
        per = [ok for row in rows for r, ok in row["reached"].items() if r == rid and (row["die"] is None or int(r) != row["die"])]
        if per:
            print(f"robot {rid}: reached {sum(per)}/{len(per)} ({100 * np.mean(per):.1f} %)")
    print(f"reached, every robot that did not die: {sum(ok for _, ok in alive)}/{len(alive)} "
          f"({100 * np.mean([ok for _, ok in alive]):.1f} %)")
    plain = [row for row in rows if row["die"] is None and row["hand"] is None]
    print(f"runs without a dead robot or a hand: {sum(row['outcome'] == 'reached' for row in plain)}/{len(plain)} reached")
    hands = [row for row in rows if row["hand"] is not None]
    print(f"hand over one robot: {sum(row['outcome'] == 'reached' for row in hands)}/{len(hands)} runs reached")
    dead = [row for row in rows if row["die"] is not None]
    named = sum(1 for row in dead if row["died"] and (row.get("failed_robot") == row["die"] or row.get("stops", {}).get(row["die"]) is False))
    print(f"robot dies: {sum(row['died'] for row in dead)}/{len(dead)} died mid-run; named (error or unconfirmed stop) "
          f"in {named}/{sum(row['died'] for row in dead)}; its stop reported confirmed: "
          f"{sum(1 for row in dead if row['died'] and row.get('stops', {}).get(row['die']))}")
    print(f"collisions (samples with two plates overlapping): {sum(row['collisions'] for row in rows)}; closest two robots "
          f"came {min(row['min_distance_cm'] for row in rows):.1f} cm")
    print(f"commands executed twice: {sum(row['twice'] for row in rows)}")
    print(f"moves without a fresh pose of that robot: {sum(row['blind'] for row in rows)}")
    print(f"stops reported confirmed but not executed: {sum(row['false_stops'] for row in rows)}")
    outcomes: dict = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    print(f"outcomes: {outcomes}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
