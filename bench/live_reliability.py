"""Reliability of the live run on the simulated robot under faults (issue 5's acceptance run).

    python bench/live_reliability.py [--runs 100] [--calibration table3|hidden] [--vanish 5] [--stress all]
                                     [--camera hidden] [--detector data/detector/detector_widened.pt]
                                     [--family faults|boxes] [--max-boxes 3]

Each run draws a robot pose anywhere in the arena (any heading) and a target anywhere, starts a fresh
simulated robot (its own hidden calibration constants, slip and noise) behind a pty, and drives it
with 20 % packet loss, 5 % corrupted frames, 25 % ACK loss and 10 % dropped or black camera frames.
It counts, from the run's own event log and the simulator's independent report: runs that reached
the target (and of those, ``reached_truly``: the simulator's true pose within 15 cm of it), commands
executed more than once (executed sequence numbers against moves sent), moves sent while the pose
was unknown, and runs that ended without the motors stopped. ``--vanish N`` adds N runs in which
the simulator is killed mid-run: each must fail with LinkLost and leave its log and last known pose
on disk. ``--calibration table3`` (default) drives every robot with Table 3's nominal constants, up
to 15 % off its hidden ones, so the closed loop has to absorb the error; ``hidden`` gives it the
true constants (a perfect calibration). ``--camera hidden`` sees the floor through real rigs'
cameras (tilted up to 8 degrees, height error, wide-angle barrel distortion; ``--cameras`` of them,
cycled through the runs), each calibrated once from the printed board shown to the simulated camera
(hsp_lib.vision.floorcal_eval.calibrate_views), and the runs use that floor calibration; robot and
target are then drawn where the camera sees them.

``--stress all`` switches the harsher camera conditions on (issue 14): run i's simulated camera
shows stress family ``LIVE_FAMILIES[i % len]`` of :mod:`hsp_lib.vision.stress` in every frame
(drawn anew per frame); ``--stress NAME`` one family in every run; ``--stress-p`` below 1 shows it
in that share of the frames only (a hand or a cable that comes and goes). The tally then also
counts ``tracked_moves`` (moves made on a flagged tracked pose), refused and unconfirmed headings;
``blind_moves`` counts moves made without a heading accepted (or a pose tracked) since the previous
move. ``--stress`` and ``--camera hidden`` combine (the family seen through the hidden camera).
``remeasured`` counts the observations that needed more than ``perception_retries`` frames (the
session re-measures up to ``remeasure_frames`` while the camera gives usable frames: a hand or a
cable in another place in every frame), ``frames_per_pose_max`` the most frames one accepted pose
took. ``--detector PATH`` runs with other weights (e.g. ``data/detector/detector_widened.pt``).

``--family boxes`` puts 1 to ``--max-boxes`` boxes (:data:`hsp_lib.vision.boxes.BOX`) on the floor of
every run, on plots between the robot and the target (the rectangle their plots span, one plot
wider), never on either's plot, always leaving a way through (a 4-neighbour search over the plots in
view), each up to 3 cm off its plot's centre; the run plans with ``--box-planner`` (``guarded``). The
tally adds ``bumps`` (the session's and the simulator's own count: the goal is 0),
``poses_on_blocked`` (measured poses on a plot the camera marked blocked: 0) and ``boxes_missed``
(placed boxes whose plot the camera did not mark blocked).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np
import torch

from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.camera import SimCamera
from hsp_lib.robot.link import LinkLost
from hsp_lib.robot.live import LiveConfig, check_log, run_live
from hsp_lib.robot.simrobot import ARENA_H_CM, ARENA_W_CM, SimParams
from hsp_lib.vision import boxes as box_mod
from hsp_lib.vision import floorcal_eval, scene, stress
from hsp_lib.vision.detector import load_detector
from hsp_lib.vision.floorcal import BOARD
from hsp_lib.vision.rig import RIG

FAULTS = dict(p_loss=0.2, p_corrupt=0.05, p_ack_loss=0.25)
CAMERA = dict(p_drop=0.05, p_black=0.05)
TRUE_REACH_CM = 15.0
"""A run that says "reached" truly did when the simulator's true pose is this close to the target
(half a 30 cm plot): a wrong target or grid would make the loop believe it arrived elsewhere."""
LIVE_FAMILIES = tuple(f for f in stress.FAMILIES if f not in stress.EXTREME + ("clean",) and not f.startswith("out_of_frame"))
"""The families a live run can show (the robot's own position decides how much of it is in view)."""


def in_view(cam, xy, radius_cm, margin_px=4.0) -> bool:
    """The disc of ``radius_cm`` around floor point ``xy`` lies inside the frame of camera ``cam``."""
    if cam is None:
        return True
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    px = cam.floor_to_px(np.column_stack([xy[0] + radius_cm * np.cos(t), xy[1] + radius_cm * np.sin(t)]))
    return bool(np.all((px > margin_px) & (px < np.array([799, 599]) - margin_px)))


def draw(rng, cam=None):
    while True:
        robot = (rng.uniform(11, ARENA_W_CM - 11), rng.uniform(11, ARENA_H_CM - 11), rng.uniform(0, 360))
        target = (rng.uniform(10, ARENA_W_CM - 10), rng.uniform(10, ARENA_H_CM - 10))
        if (np.hypot(robot[0] - target[0], robot[1] - target[1]) > 20 and in_view(cam, robot, 14.0)
                and in_view(cam, target, 12.0)):
            return robot, target


def draw_boxes(rng, robot, target, max_boxes: int, tries: int = 200) -> list[tuple]:
    """1..``max_boxes`` boxes on distinct plots between the robot and the target (see the module
    docstring); the free plots in view still connect the two."""
    rc = box_mod.cell_of(robot, target)
    lo = (min(rc[0], 0) - 1, min(rc[1], 0) - 1)
    hi = (max(rc[0], 0) + 1, max(rc[1], 0) + 1)

    def in_view(c):
        x, y = target[0] + RIG.cell_cm * c[0], target[1] + RIG.cell_cm * c[1]
        return 15 <= x <= ARENA_W_CM - 15 and 15 <= y <= ARENA_H_CM - 15
    cells = [(c, r) for c in range(lo[0], hi[0] + 1) for r in range(lo[1], hi[1] + 1)
             if (c, r) not in ((0, 0), rc) and in_view((c, r))]
    for _ in range(tries):
        n = int(rng.integers(1, max_boxes + 1))
        if len(cells) < n:
            return []
        pick = [cells[i] for i in rng.choice(len(cells), n, replace=False)]
        out = [(target[0] + RIG.cell_cm * c + rng.uniform(-3, 3), target[1] + RIG.cell_cm * r
                + rng.uniform(-3, 3)) for c, r in pick]
        try:
            box_mod.check_boxes(out, target, robot[:2])
        except ValueError:
            continue
        seen, todo = {rc}, [rc]                   # a way through over the free plots in view
        while todo:
            c = todo.pop()
            for d in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                nb = (c[0] + d[0], c[1] + d[1])
                if nb not in seen and nb not in pick and (in_view(nb) or nb == (0, 0)):
                    seen.add(nb)
                    todo.append(nb)
        if (0, 0) in seen:
            return out
    return []


def board_calibration(cam, workdir: Path):
    """The floor calibration of the simulated camera ``cam`` from the printed board shown to it."""
    sc = SimCamera(workdir / "no_pose.json", None, camera_model=cam)
    poses = scene.calibration_poses(BOARD)
    frames = []
    for p in poses:
        sc.show_board(BOARD, p)
        frames.append(sc.read())
    return floorcal_eval.calibrate_views(frames, poses, BOARD, source="bench/live_reliability.py")[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--vanish", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calibration", choices=("table3", "hidden"), default="table3")
    ap.add_argument("--camera", choices=("perfect", "hidden"), default="perfect")
    ap.add_argument("--cameras", type=int, default=5, help="hidden cameras cycled through the runs (--camera hidden)")
    ap.add_argument("--time-scale", type=float, default=40.0)
    ap.add_argument("--stress", default="none", choices=("none", "all") + stress.FAMILIES,
                    help="harsher camera conditions: none, all (run i shows LIVE_FAMILIES[i %% n]) or one family")
    ap.add_argument("--stress-p", type=float, default=1.0,
                    help="probability that a frame shows the run's stress family (1.0: every frame)")
    ap.add_argument("--detector", default=None,
                    help="detector weights (e.g. data/detector/detector_shipped_v1.pt; default: data/detector/detector.pt)")
    ap.add_argument("--family", choices=("faults", "boxes"), default="faults",
                    help="faults: the runs as above; boxes: also 1..--max-boxes boxes between robot and target")
    ap.add_argument("--max-boxes", type=int, default=3, help="--family boxes: most boxes per run")
    ap.add_argument("--box-planner", choices=("guarded", "repair"), default="guarded", help="--family boxes: planner")
    ap.add_argument("--out", default=None, help="folder for per-run logs (default: a temporary folder)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(a.out or tempfile.mkdtemp(prefix="hsp-reliability-"))
    det = load_detector() if a.detector is None else load_detector(a.detector)
    rng = np.random.default_rng(a.seed)
    tally = dict(runs=0, reached=0, failed=0, executed_twice=0, executed_not_sent=0, blind_moves=0, tracked_moves=0,
                 not_stopped=0, plans_repaired=0, moves=0, retries=0, duplicate_acks=0, frames_bad=0, deviations=0,
                 refusals=0, unconfirmed=0, reached_truly=0, reached_elsewhere=0, remeasured=0, frames_per_pose_max=0,
                 perception_errors=0, bumps=0, poses_on_blocked=0, boxes_placed=0, boxes_missed=0)
    by_family: dict[str, list[int]] = {}
    t0 = time.perf_counter()
    cams, floors = [None], [None]
    if a.camera == "hidden":
        cams = [scene.sample_camera(np.random.default_rng([a.seed, k, 23])) for k in range(a.cameras)]
        floors = [board_calibration(c, out) for c in cams]
        print("  hidden cameras (tilt deg, k1) -> recovered tilt: " + "; ".join(
            f"({c.tilt_deg:.1f}, {c.dist[0]:.2f}) -> {f.camera_pose()['tilt_deg']:.1f}" for c, f in zip(cams, floors)))
    for i in range(a.runs):
        cam, floor = cams[i % len(cams)], floors[i % len(floors)]
        robot, target = draw(rng, cam)
        placed = draw_boxes(rng, robot, target, a.max_boxes) if a.family == "boxes" else []
        if a.family == "boxes" and not placed:
            while not placed:                    # a start with no room between robot and target: draw again
                robot, target = draw(rng, cam)
                placed = draw_boxes(rng, robot, target, a.max_boxes)
        fam = None if a.stress == "none" else (LIVE_FAMILIES[i % len(LIVE_FAMILIES)] if a.stress == "all" else a.stress)
        sim = SimParams(seed=a.seed * 100000 + i, x=robot[0], y=robot[1], heading=robot[2], time_scale=a.time_scale,
                        **FAULTS)
        cal = Calibration.table3("unit") if a.calibration == "table3" else Calibration(*sim.hidden(), "hidden")
        cal.floor = floor
        try:
            summary, run, rep = run_live(sim=sim, calibration=cal, detector=det, out_dir=out / f"run{i:03d}",
                                         target_cm=target, sim_camera=dict(CAMERA, seed=i, camera_model=cam,
                                                                           stress=fam, stress_p=a.stress_p),
                                         link_kw=dict(reply_timeout_s=0.08, retries=25, seed=i), boxes=placed or None,
                                         config=LiveConfig(planner=a.box_planner) if placed else None)
            ok = summary["outcome"] == "reached"
        except Exception as e:                      # counted, never hidden
            print(f"run {i}: {type(e).__name__}: {e}", file=sys.stderr)
            saved = json.loads((out / f"run{i:03d}" / "live_log.json").read_text())
            summary, ok, rep, run = saved["summary"], False, None, None
            sim_rep = out / f"run{i:03d}" / "sim" / "report.json"
            if placed and sim_rep.exists():
                tally["bumps"] += max(int(summary.get("bumps") or 0), json.loads(sim_rep.read_text())["counts"]["bumps"])
        tally["runs"] += 1
        if ok and rep is not None:           # the simulator's true pose, not the loop's belief
            truly = bool(np.hypot(rep["pose"]["x"] - target[0], rep["pose"]["y"] - target[1]) < TRUE_REACH_CM)
            tally["reached_truly" if truly else "reached_elsewhere"] += 1
        tally["reached" if ok else "failed"] += 1
        fr = by_family.setdefault(str(fam), [0, 0])
        fr[0], fr[1] = fr[0] + 1, fr[1] + int(ok)
        if run is not None and placed:
            tally["bumps"] += max(summary["bumps"], rep["counts"]["bumps"])
            tally["boxes_placed"] += len(placed)
            g = run.grid
            cells = {(g.target_cell[0] + c, g.target_cell[1] + r) for c, r in (box_mod.cell_of(b, target) for b in placed)}
            tally["boxes_missed"] += len(cells - set(run.blocked))
            tally["poses_on_blocked"] += sum(1 for e in run.events if e["ev"] == "pose" and e["cell"] is not None
                                             and tuple(e["cell"]) in set(run.blocked))
        if run is not None:
            log = check_log(run.events)
            sent = [e["seq"] for e in run.events if e["ev"] == "move"]
            executed = [e["seq"] for e in rep["executed"] if e["type"] == "M"]
            tally["executed_twice"] += len(executed) - len(set(executed))
            tally["executed_not_sent"] += len(set(executed) - set(sent)) + max(0, len(executed) - len(sent))
            tally["blind_moves"] += log["blind_moves"]
            for k in ("tracked_moves", "refusals", "unconfirmed", "perception_errors"):
                tally[k] += log[k]
            tally["not_stopped"] += int(rep["moving"] or rep["last_command"] != "S")
            tally["moves"] += len(sent)
            tally["retries"] += summary["link"]["retries"]
            tally["duplicate_acks"] += summary["link"]["duplicate_acks"]
            tally["frames_bad"] += summary["frames_bad"]
            tally["deviations"] += summary["deviations"]
            tally["plans_repaired"] += sum(1 for e in run.events if e["ev"] == "plan" and e["repaired"])
            tally["remeasured"] += sum(1 for e in run.events if e["ev"] == "remeasuring")
            tally["frames_per_pose_max"] = max([tally["frames_per_pose_max"]] + [e.get("frames", 1) for e in run.events
                                                                                 if e["ev"] == "pose"])
        if (i + 1) % 10 == 0:
            print(f"  {i + 1}/{a.runs} runs, {tally['reached']} reached, {time.perf_counter() - t0:.0f} s", flush=True)
    vanish = dict(runs=0, link_lost=0, log_saved=0, last_pose_saved=0)
    for j in range(a.vanish):
        robot, target = draw(rng)
        sim = SimParams(seed=900000 + j, x=robot[0], y=robot[1], heading=robot[2], time_scale=2.0)
        d = out / f"vanish{j:02d}"
        delay = 0.3 + 0.3 * j

        def kill_later(run, proc, delay=delay):
            threading.Timer(delay, proc.kill).start()
        vanish["runs"] += 1
        try:
            run_live(sim=sim, detector=det, out_dir=d, target_cm=target, on_start=kill_later,
                     link_kw=dict(reply_timeout_s=0.08))
        except LinkLost:
            vanish["link_lost"] += 1
        except Exception as e:
            print(f"vanish run {j}: {type(e).__name__}: {e}", file=sys.stderr)
        p = d / "live_log.json"
        if p.exists():
            vanish["log_saved"] += 1
            vanish["last_pose_saved"] += int(json.loads(p.read_text())["summary"]["last_pose"] is not None)
    wall = time.perf_counter() - t0
    print(json.dumps({"family": a.family, "max_boxes": a.max_boxes if a.family == "boxes" else None,
                      "box_planner": a.box_planner if a.family == "boxes" else None, "calibration": a.calibration, "camera_model": a.camera, "detector": a.detector or "default (data/detector/detector.pt)",
                      "faults": FAULTS, "camera": CAMERA,
                      "stress": a.stress, "stress_p": a.stress_p,
                      "runs_reached_by_family": by_family, "random_runs": tally,
                      "port_vanishing": vanish, "wall_s": round(wall, 1), "logs": str(out)}, indent=1))
    bad = (tally["failed"] or tally["executed_twice"] or tally["executed_not_sent"] or tally["blind_moves"]
           or tally["not_stopped"] or tally["bumps"] or tally["poses_on_blocked"] or vanish["link_lost"] != vanish["runs"] or vanish["log_saved"] != vanish["runs"])
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
