"""Times one perception cycle on an 800x600 frame, single-threaded on CPU, against the paper's Table 11.

    python bench/perception.py [--frames 50] [--weights data/detector/detector.pt] [--stress-frames 100]

The cycle is what the robot link runs per frame: detect robot and target (shrink + CNN + decode),
the robust heading on the robot's box, the grid plot (equations 2-4) and the corrections. The paper's
lower bound for detecting the state of the environment is 1085 ms (Table 11, sum of the minimum
times); its object detection alone took 820-920 ms, its angle step 40-60 ms. A benchmark, not a test.

Then the stress table (issue 14, :mod:`hsp_lib.vision.stress`): ``--stress-frames`` held-out frames
per condition family through the same cycle: recall, precision, centre error (cm, the rig's single
px/cm scale), heading error of the returned headings, flips, refusals, wrong cell or direction among
the corrections given, the cycle time per family, and the issue's goals per family.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import pandas as pd  # noqa: E402

from hsp_lib.vision import scene, stress  # noqa: E402
from hsp_lib.vision.detector import DEFAULT_WEIGHTS, load_detector  # noqa: E402
from hsp_lib.vision.frames import check_frame  # noqa: E402
from hsp_lib.vision.gridplot import correction, plot_grid  # noqa: E402
from hsp_lib.vision.heading import paper_heading, robust_heading  # noqa: E402
from hsp_lib.vision.perception import perceive  # noqa: E402

PAPER_TOTAL_MIN_MS = 1085.0
PAPER_DETECT_MIN_MS = 820.0
PAPER_ANGLE_MIN_MS = 40.0
PAPER_PARCEL_MIN_MS = 15.0


def timed(fn, items, repeats):
    ts = []
    for _ in range(repeats):
        for it in items:
            t = time.perf_counter()
            fn(it)
            ts.append((time.perf_counter() - t) * 1000)
    return float(np.median(ts)), float(np.percentile(ts, 95))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    ap.add_argument("--stress-frames", type=int, default=100, help="held-out frames per stress family (0: no table)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    det = load_detector(a.weights)
    print(f"weights {a.weights} (dominance {det.dominance or 'none'}, rig_match {det.rig_match})")
    frames = []
    for i in range(a.frames * 2):
        f = scene.random_frame(50_000 + i, "all", p_robot=1.0, p_target=1.0)[0]
        try:
            check_frame(f)                  # a blown-out render would make perceive raise: skip it
        except ValueError:
            continue
        frames.append(f)
        if len(frames) == a.frames:
            break
    perceive(frames[0], det)                                           # warm-up
    dets = [det.detect(f) for f in frames]
    ok = [(f, d) for f, d in zip(frames, dets) if d.robot is not None and d.target is not None]
    rows = [
        ("full cycle (detect + robust heading + grid)", timed(lambda f: perceive(f, det), frames, a.repeats),
         PAPER_TOTAL_MIN_MS),
        ("full cycle without auto gain", timed(lambda f: perceive(f, det, gain=False), frames, a.repeats),
         PAPER_TOTAL_MIN_MS),
        ("full cycle with the paper's heading", timed(lambda f: perceive(f, det, "paper"), frames, a.repeats),
         PAPER_TOTAL_MIN_MS),
        ("detector alone", timed(det.detect, frames, a.repeats), PAPER_DETECT_MIN_MS),
        ("robust heading alone (with its shape checks)",
         timed(lambda fd: robust_heading(fd[0], fd[1].robot.box, center=fd[1].robot.center), ok, a.repeats),
         PAPER_ANGLE_MIN_MS),
        ("robust heading alone, no shape checks", timed(lambda fd: robust_heading(fd[0], fd[1].robot.box, check=None),
                                                        ok, a.repeats), PAPER_ANGLE_MIN_MS),
        ("paper heading alone", timed(lambda fd: paper_heading(fd[0], fd[1].robot.box), ok, a.repeats),
         PAPER_ANGLE_MIN_MS),
        ("grid plot + corrections", timed(lambda fd: correction(plot_grid(fd[1].robot.box, fd[1].robot.center,
                                                                          fd[1].target.center), 10.0), ok, a.repeats),
         PAPER_PARCEL_MIN_MS),
    ]
    print(f"perception on {len(frames)} rendered 800x600 frames x {a.repeats}, torch threads = "
          f"{torch.get_num_threads()}, CPU")
    print(f"{'step':46s} {'median ms':>10s} {'p95 ms':>8s} {'paper min ms':>13s} {'ratio':>8s}")
    for name, (med, p95), paper in rows:
        print(f"{name:46s} {med:10.2f} {p95:8.2f} {paper:13.0f} {paper / med:7.0f}x")
    full = rows[0][1][0]
    print(f"goal: full cycle <= 40 ms (ratio >= 25x): {'met' if full <= 40 else 'NOT met'} "
          f"({full:.1f} ms, {PAPER_TOTAL_MIN_MS / full:.0f}x); issue 14's goal <= 20 ms: "
          f"{'met' if full <= 20 else 'NOT met'}")
    if a.stress_frames > 0:
        stress_report(det, a.stress_frames, a.weights)


def stress_report(det, n: int, det_name: str = "") -> None:
    t0 = time.perf_counter()
    rows = stress.stress_rows(det, stress.FAMILIES, stress.held_out_seeds(n))
    table = stress.stress_table(rows)
    goals = stress.goals(table)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(f"\nstress families ({n} held-out frames each, seeds {stress.HELD_OUT_START}..; "
              f"{time.perf_counter() - t0:.0f} s), detector {det_name} + robust heading with its shape checks")
        cols = ["family", "n", "robot_recall", "robot_recall_no_gain", "robot_precision", "target_recall", "target_recall_known",
                "centre_err_cm_mean", "centre_err_cm_max", "returned", "heading_mean_deg", "heading_p99_deg",
                "heading_max_deg", "flips", "unchecked_returned", "unchecked_p99_deg", "unchecked_flips", "refused_frames", "refused_headings", "corrections", "wrong_cell",
                "wrong_dir", "wrong_cell_or_dir", "wrong_cell_rig_scale", "ms_median"]
        print(table[cols].round(3).to_string(index=False))
        print("\ngoals (zero flips, p99 <= 3 deg, robot and target recall >= 0.98 except the extreme families):")
        print(goals.to_string(index=False))
    ms = rows.ms.dropna()
    print(f"perception cycle over all stress frames: median {ms.median():.1f} ms, p95 {np.percentile(ms, 95):.1f} ms, "
          f"goal <= 20 ms: {'met' if ms.median() <= 20 else 'NOT met'} (median)")


if __name__ == "__main__":
    main()
