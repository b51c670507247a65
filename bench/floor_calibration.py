"""Floor-plane calibration (issue 14): cells, directions and corrections with and without it.

    python bench/floor_calibration.py [--cameras 3] [--scenes 150] [--tilt 6 8] [--bucket clean]

For each hidden camera (tilted ``--tilt`` degrees off vertical, height off by up to 5 %, barrel
distortion k1 -0.2..-0.3, drawn from its seed) the printed board is rendered in the calibration
poses and the camera calibrated (hsp_lib.vision.floorcal_eval.calibrate_sim_camera); then the same
held-out scenes (seeds 7000+, never the detector's training seeds) are perceived through a perfect
camera (scale mode, the paper's setting), through the hidden camera in scale mode (uncalibrated) and
through it with the calibration. Centre error = the robot's position relative to the target on the
floor, what the grid and the corrections rest on. A benchmark, not a test.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from hsp_lib.vision import floorcal_eval  # noqa: E402
from hsp_lib.vision.detector import DEFAULT_WEIGHTS, load_detector  # noqa: E402

COLUMNS = {"camera": "camera", "found_pct": "found %", "centre_err_mean_cm": "centre err mean cm",
           "centre_err_p99_cm": "p99 cm", "heading_err_mean_deg": "heading err mean deg", "heading_err_p99_deg": "p99 deg",
           "wrong_cell_pct": "wrong cell %", "wrong_direction_pct": "wrong direction %",
           "wrong_cell_all_pct": "wrong cell % (all)", "off_grid_pct": "off grid %", "correction_err_p99_cm": "correction err p99 cm",
           "reprojection_px": "reprojection px", "cycle_ms_median": "cycle ms"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cameras", type=int, default=3, help="hidden cameras (seeds 0..n-1)")
    ap.add_argument("--scenes", type=int, default=150, help="held-out scenes per camera")
    ap.add_argument("--tilt", type=float, nargs=2, default=(6.0, 8.0), help="tilt range, degrees off vertical")
    ap.add_argument("--bucket", default="clean", help="randomisation bucket of the scenes (hsp_lib.vision.scene.BUCKETS)")
    ap.add_argument("--margin-cm", type=float, default=1.0, help="count a cell only this far inside it")
    ap.add_argument("--margin-deg", type=float, default=3.0, help="count a direction only this far inside its quarter")
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    det = load_detector(a.weights)
    table, recov = floorcal_eval.compare(det, tuple(range(a.cameras)), a.scenes, tilt_deg=tuple(a.tilt), bucket=a.bucket,
                                         margin_cm=a.margin_cm, margin_deg=a.margin_deg)
    print(f"floor-plane calibration: {a.cameras} hidden cameras (tilt {a.tilt[0]:g}-{a.tilt[1]:g} deg, k1 -0.2..-0.3), "
          f"{a.scenes} held-out '{a.bucket}' scenes each, torch threads = {torch.get_num_threads()}")
    print("\nthe hidden cameras, recovered from rendered board views:")
    for k, r in enumerate(recov):
        print(f"  camera {k}: " + "; ".join(f"{q} {h:.3f} -> {v:.3f}" for q, h, v in
                                            zip(r.quantity, r.hidden, r.recovered)))
    rec = pd.concat(recov)
    worst = rec.assign(abs_err=rec.error.abs()).groupby("quantity", sort=False).abs_err.max()
    print("  worst |error| over the cameras: " + "; ".join(f"{q} {v:.3g}" for q, v in worst.items()))
    print(f"\ncells counted when the true centre is >= {a.margin_cm:g} cm inside its plot and on the grid, "
          f"directions when >= {a.margin_deg:g} deg inside their quarter:")
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table[list(COLUMNS)].rename(columns=COLUMNS).round(3).to_string(index=False))
    ok = floorcal_eval.goal_met(table)
    print(f"\ngoal (issue 14): wrong cell and direction <= 1 % after calibration with tilt up to {a.tilt[1]:g} deg "
          f"and wide-angle distortion: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
