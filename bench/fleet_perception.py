"""Perception of three robots in one frame: the cycle time and the stress families with a fleet in view.

    python bench/fleet_perception.py [--frames 30] [--cycle-frames 30] [--robots 3] [--no-swaps]
                                     [--families clean,shadow,...] [--weights data/detector/detector.pt]

The cycle (:func:`hsp_lib.vision.fleet.perceive_fleet`) is what a fleet's live loop would run per
frame: the detector once, then per robot the robust heading and the plate's identity
(:mod:`hsp_lib.vision.identity`), then the refusals (roster, two claims, the tracks). It is timed on
clean held-out fleet frames, single-threaded on CPU, interleaved frame by frame with the one-robot
cycle (:func:`hsp_lib.vision.perception.perceive`) on the same frames, so a shared machine's load
reaches both alike.

Then the stress families of ``bench/perception.py`` (:mod:`hsp_lib.vision.stress`) with the robots in
view (:func:`hsp_lib.vision.fleet_scene.fleet_family_scene`, held-out seeds): robot recall,
identity recall (the right identity given), wrong identities (the goal is 0), the heading error of
the identified robots (p99), headings refused, and with swaps (default) a second frame per draw with
two robots' plates exchanged under a tracker of the first: a swapped identity given is counted (the
goal is 0). The row ``randomised`` is the renderer's every randomisation at once (JPEG, noise,
blur, scale, colour jitter, distractors) instead of a stress condition. A benchmark, not a test.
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

from hsp_lib.vision import stress  # noqa: E402
from hsp_lib.vision.detector import DEFAULT_WEIGHTS, load_detector  # noqa: E402
from hsp_lib.vision.fleet import DETECTION, HEADING, IDENTITY, perceive_fleet  # noqa: E402
from hsp_lib.vision.fleet_scene import RANDOMISED, fleet_family_scene, render_fleet_scene  # noqa: E402
from hsp_lib.vision.fleet_stress import fleet_rows, fleet_table  # noqa: E402
from hsp_lib.vision.perception import perceive  # noqa: E402


def cycle(det, n: int, n_robots: int) -> None:
    frames = []
    for sd in stress.held_out_seeds(n, offset=50_000):
        fs = fleet_family_scene("clean", sd, n_robots)
        frames.append((render_fleet_scene(fs)[0], fs.identities))
    perceive_fleet(frames[0][0], det)                                  # warm-up
    perceive(frames[0][0], det)
    fleet_ms, one_ms, stages = [], [], {}
    for k, (f, ids) in enumerate(frames):
        order = (0, 1) if k % 2 == 0 else (1, 0)
        for which in order:
            t = time.perf_counter()
            if which == 0:
                perceive_fleet(f, det, roster=ids, timings=stages)
                fleet_ms.append((time.perf_counter() - t) * 1000)
            else:
                perceive(f, det)
                one_ms.append((time.perf_counter() - t) * 1000)
    print(f"cycle on {n} clean held-out frames with {n_robots} robots, torch threads = {torch.get_num_threads()}, CPU")
    print(f"{'step':50s} {'median ms':>10s} {'p95 ms':>8s}")
    for name, ts in ((f"fleet cycle, {n_robots} robots (detect + per robot heading + identity)", fleet_ms),
                     ("  of it: " + DETECTION, stages[DETECTION]), ("  of it: " + HEADING, stages[HEADING]),
                     ("  of it: " + IDENTITY, stages[IDENTITY]),
                     ("one-robot cycle on the same frames (perceive)", one_ms)):
        print(f"{name:50s} {np.median(ts):10.2f} {np.percentile(ts, 95):8.2f}")
    print(f"per robot beyond the detector: {(np.median(fleet_ms) - np.median(stages[DETECTION])) / n_robots:.1f} ms")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=30, help="held-out fleet frames per stress family (0: none)")
    ap.add_argument("--cycle-frames", type=int, default=30, help="clean fleet frames the cycle is timed on")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--families", default=",".join(stress.FAMILIES + (RANDOMISED,)),
                    help=f"stress families, and {RANDOMISED!r}: the renderer's every randomisation at once")
    ap.add_argument("--no-swaps", action="store_true", help="skip the swapped second frames")
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    det = load_detector(a.weights)
    print(f"weights {a.weights}")
    if a.cycle_frames > 0:
        cycle(det, a.cycle_frames, a.robots)
    if a.frames <= 0:
        return
    fams = [f if f == RANDOMISED else stress.check_family(f) for f in a.families.split(",")]
    t0 = time.perf_counter()
    rows = fleet_rows(det, fams, stress.held_out_seeds(a.frames), a.robots, swaps=not a.no_swaps)
    table = fleet_table(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(f"\nstress families with {a.robots} robots in view ({a.frames} held-out frames each, seeds "
              f"{stress.HELD_OUT_START}..; {time.perf_counter() - t0:.0f} s)")
        print(table.round(3).to_string(index=False))
    real = rows[(rows.frame == "single") & (rows.robot >= 0)]
    e = real.heading_err.dropna()
    normal = real[~real.family.isin(stress.EXTREME)]
    en = normal.heading_err.dropna()
    print(f"\nall families: {len(real)} robots, identity recall {real.identity_ok.mean():.3f} "
          f"(robot recall {real.found.mean():.3f}), wrong identities {int(rows[rows.frame == 'single'].identity_wrong.sum())} "
          f"(goal 0), heading p99 {np.percentile(e, 99):.2f} deg over {len(e)} identified robots "
          f"(non-extreme families: identity recall {normal.identity_ok.mean():.3f}, heading p99 {np.percentile(en, 99):.2f} deg)")
    if not a.no_swaps:
        w = rows[(rows.frame == "swapped") & rows.robot.isin([0, 1])]
        print(f"swapped plates: {len(w)} robots, an identity the first frame gave the other robot given "
              f"{int(w.swap_given.sum())} (goal 0), refused as a swap {int(w.refusal.str.contains('swap').sum())}")
    ms = rows[rows.frame == "single"].drop_duplicates(["family", "seed"]).ms
    print(f"fleet cycle over the stress frames: median {ms.median():.1f} ms, p95 {np.percentile(ms, 95):.1f} ms")
    bad = real[~real.identity_ok & real.found]
    print("\nwhy found robots got no identity (first 70 characters, most common):")
    print(bad.refusal.str.slice(0, 70).value_counts().head(12).to_string())


if __name__ == "__main__":
    main()
