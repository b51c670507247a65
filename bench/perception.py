"""Times one perception cycle on an 800x600 frame, single-threaded on CPU, against the paper's Table 11.

    python bench/perception.py [--frames 50] [--weights data/detector/detector.pt] [--stress-frames 100]

The cycle is what the robot link runs per frame: detect robot and target (shrink + CNN + decode),
the robust heading on the robot's box, the grid plot (equations 2-4) and the corrections. The robust
heading is also timed without its edge fit (:class:`hsp_lib.vision.heading.EdgeFit`, which measures a
cut triangle) and on occluder frames (held-out seeds), where the fit runs, side by side: rows timing
the same frames are interleaved frame by frame, so a shared machine's changing load reaches them alike. The paper's
lower bound for detecting the state of the environment is 1085 ms (Table 11, sum of the minimum
times); its object detection alone took 820-920 ms, its angle step 40-60 ms. A benchmark, not a test.

Then the stress table (issue 14, :mod:`hsp_lib.vision.stress`): ``--stress-frames`` held-out frames
per condition family through the same cycle: recall, precision, centre error (cm, the rig's single
px/cm scale), heading error of the returned headings, flips, refusals, wrong cell or direction among
the corrections given, the cycle time per family, and the issue's goals per family.
"""
from __future__ import annotations

import argparse
import functools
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
from hsp_lib.vision.heading import METHODS, paper_heading, robust_heading  # noqa: E402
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


def timed_side_by_side(specs, repeats):
    """[(name, (median, p95) ms, paper ms)] for specs (name, (fn, items), paper ms). The rows that time
    the same items are interleaved: each item goes through every such row's function in turn (the
    order rotating), so a load change on a shared machine reaches all of them alike."""
    ts: dict[str, list] = {name: [] for name, _, _ in specs}
    groups: dict[int, list] = {}
    for name, (fn, items), _ in specs:
        groups.setdefault(id(items), [items, []])[1].append((name, fn))
    for items, fns in groups.values():
        for r in range(repeats):
            for i, it in enumerate(items):
                k = (r + i) % len(fns)
                for name, fn in fns[k:] + fns[:k]:
                    t = time.perf_counter()
                    fn(it)
                    ts[name].append((time.perf_counter() - t) * 1000)
    return [(name, (float(np.median(ts[name])), float(np.percentile(ts[name], 95))), paper) for name, _, paper in specs]


def perceive_without_fit(frame, det):
    """The perception cycle with the robust heading as before its edge fit (``fit=None``), for the
    side-by-side time: the method table is swapped for this call only."""
    METHODS["robust"] = _NO_FIT
    try:
        return perceive(frame, det)
    finally:
        METHODS["robust"] = robust_heading


_NO_FIT = functools.partial(robust_heading, fit=None)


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
    occ_frames = [stress.render_family("occluder", s).frame for s in stress.held_out_seeds(a.frames)]
    occ = [(f, d) for f, d in ((f, det.detect(f)) for f in occ_frames) if d.robot is not None]
    specs = [
        ("full cycle (detect + robust heading + grid)", (lambda f: perceive(f, det), frames),
         PAPER_TOTAL_MIN_MS),
        ("full cycle without auto gain", (lambda f: perceive(f, det, gain=False), frames),
         PAPER_TOTAL_MIN_MS),
        ("full cycle, robust heading without edge fit", (lambda f: perceive_without_fit(f, det), frames),
         PAPER_TOTAL_MIN_MS),
        ("full cycle with the paper's heading", (lambda f: perceive(f, det, "paper"), frames),
         PAPER_TOTAL_MIN_MS),
        ("detector alone", (det.detect, frames), PAPER_DETECT_MIN_MS),
        ("robust heading alone (with its shape checks)",
         (lambda fd: robust_heading(fd[0], fd[1].robot.box, center=fd[1].robot.center), ok),
         PAPER_ANGLE_MIN_MS),
        ("robust heading alone, without the edge fit",
         (lambda fd: robust_heading(fd[0], fd[1].robot.box, center=fd[1].robot.center, fit=None), ok),
         PAPER_ANGLE_MIN_MS),
        ("robust heading alone, no shape checks",
         (lambda fd: robust_heading(fd[0], fd[1].robot.box, check=None), ok), PAPER_ANGLE_MIN_MS),
        ("robust heading, occluder frames",
         (lambda fd: robust_heading(fd[0], fd[1].robot.box, center=fd[1].robot.center), occ), PAPER_ANGLE_MIN_MS),
        ("robust heading, occluder frames, no edge fit",
         (lambda fd: robust_heading(fd[0], fd[1].robot.box, center=fd[1].robot.center, fit=None), occ),
         PAPER_ANGLE_MIN_MS),
        ("paper heading alone", (lambda fd: paper_heading(fd[0], fd[1].robot.box), ok),
         PAPER_ANGLE_MIN_MS),
        ("grid plot + corrections",
         (lambda fd: correction(plot_grid(fd[1].robot.box, fd[1].robot.center, fd[1].target.center), 10.0), ok),
         PAPER_PARCEL_MIN_MS),
    ]
    rows = timed_side_by_side(specs, a.repeats)
    print(f"perception on {len(frames)} rendered 800x600 frames x {a.repeats}, torch threads = "
          f"{torch.get_num_threads()}, CPU")
    print(f"{'step':46s} {'median ms':>10s} {'p95 ms':>8s} {'paper min ms':>13s} {'ratio':>8s}")
    for name, (med, p95), paper in rows:
        print(f"{name:46s} {med:10.2f} {p95:8.2f} {paper:13.0f} {paper / med:7.0f}x")
    full = rows[0][1][0]
    ms = {name: med for name, (med, _), _ in rows}
    print(f"the edge fit's cost (interleaved): full cycle x{full / ms['full cycle, robust heading without edge fit']:.3f}, "
          f"heading x{ms['robust heading alone (with its shape checks)'] / ms['robust heading alone, without the edge fit']:.2f}, "
          f"heading on occluder frames x{ms['robust heading, occluder frames'] / ms['robust heading, occluder frames, no edge fit']:.2f}")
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
