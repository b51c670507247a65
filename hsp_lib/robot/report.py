"""The robot notebooks' sections of ``results/paper_vs_kit.md`` (calibration: notebook 06; live run: 07).

Every kit number is read from the notebook's metrics or tables, every paper number from
``data/paper_results.json`` or the paper's Table 3 as the notebook transcribes it.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from ..kit.record import markdown_table

PAPER_RESULTS = Path(__file__).resolve().parents[2] / "data" / "paper_results.json"


def calibration_section(table3: pd.DataFrame, metrics: Mapping[str, Any]) -> str:
    """Notebook 06 beside the paper's Table 3 (encoder counts per action) and its calibration program (Figure 13)."""
    for k in ("counts_per_cm", "counts_per_deg", "n_moves", "simulated"):
        if k not in metrics:
            raise KeyError(f"calibration report: metric {k!r} not recorded")
    lines = ["## Robot calibration (notebook 06; paper Section 4.2, Table 3, Figure 13)", "",
             "- Paper: Table 3's encoder counts per action, found with its calibration program; no uncertainty given.",
             f"- Kit: counts fitted through the origin from {int(metrics['n_moves'])} camera-measured test moves: "
             f"{metrics['counts_per_cm']:.2f} counts per cm, {metrics['counts_per_deg']:.3f} per degree"
             + (f" (relative standard errors {100 * metrics['rel_se_counts_per_cm']:.2f}% and {100 * metrics['rel_se_counts_per_deg']:.2f}%)"
                if "rel_se_counts_per_cm" in metrics and "rel_se_counts_per_deg" in metrics else "") + ".", ""]
    if metrics["simulated"] and "error_counts_per_cm" in metrics:
        lines[-1:] = [f"- On the simulated robot the fit is {100 * metrics['error_counts_per_cm']:+.2f}% (per cm) and "
                      f"{100 * metrics['error_counts_per_deg']:+.2f}% (per degree) off its hidden constants.", ""]
    lines += [markdown_table(table3)]
    if "floor_recovered_tilt_deg" in metrics:  # the floor-plane calibration (beyond the paper: it uses one px/cm scale)
        m = metrics
        lines += ["", "- Beyond the paper, which maps pixels to the floor with one scale: the floor-plane calibration "
                  f"recovers the simulated camera's hidden tilt {m['floor_hidden_tilt_deg']:.2f} degrees as "
                  f"{m['floor_recovered_tilt_deg']:.2f}, its height {m['floor_hidden_height_cm']:.1f} cm as "
                  f"{m['floor_recovered_height_cm']:.1f}, its lens k1 {m['floor_hidden_k1']:.3f} as {m['floor_recovered_k1']:.3f}. "
                  f"Wrong cells through that camera: {m['floor_uncalibrated_wrong_cell_pct']:.1f}% with one scale, "
                  f"{m['floor_calibrated_wrong_cell_pct']:.1f}% calibrated (a perfect camera with one scale: "
                  f"{m['floor_perfect_wrong_cell_pct']:.1f}%); wrong directions {m['floor_uncalibrated_wrong_direction_pct']:.1f}% "
                  f"and {m['floor_calibrated_wrong_direction_pct']:.1f}%."]
    return "\n".join(lines) + "\n"


def live_section(table11: pd.DataFrame, metrics: Mapping[str, Any]) -> str:
    """Notebook 07 beside the paper's Table 11 (stage times) and its live run (Section 5.5, Figure 28)."""
    for k in ("outcome", "actions", "blind_moves", "stop_acknowledged", "simulated"):
        if k not in metrics:
            raise KeyError(f"live-run report: metric {k!r} not recorded")
    paper = json.loads(PAPER_RESULTS.read_text())["table11_ms"]
    lo, hi = paper["total"]
    lines = ["## Live run and stage times (notebook 07; paper Section 5.5, Table 11, Figure 28)", "",
             f"- Paper: one perception-to-command cycle takes {lo}-{hi} ms (Table 11's stages summed); the robot "
             "reaches its target in the real room (Figure 28).",
             f"- Kit ({'simulated robot behind a pty, rendered camera' if metrics['simulated'] else 'real robot and camera'}): "
             f"outcome **{metrics['outcome']}** after {int(metrics['actions'])} actions, {int(metrics['blind_moves'])} moves "
             f"made without a fresh accepted pose, stop acknowledged: {bool(metrics['stop_acknowledged'])}"
             + (f", true final distance to the target centre {metrics['final_distance_to_target_cm']:.1f} cm"
                if "final_distance_to_target_cm" in metrics else "") + "."]
    if "grid_step" in metrics:
        cam = {"hidden": "a hidden real-rig camera (tilt, height error, lens distortion; notebook 06 calibrated it from "
                         "the board)", "perfect": "the perfect simulated camera", "real": "the real camera"}
        lines.append(f"- Kit's camera: {cam.get(metrics.get('sim_camera_model', ''), metrics.get('sim_camera_model'))}; "
                     + ("cells, corrections and moves in floor cm through the floor calibration" if metrics["grid_step"] == "floor"
                        else "the paper's box step (equation 2, one px/cm scale)") + ".")
    if "box_wrong_cell_pct" in metrics and "floor_wrong_cell_pct" in metrics:
        lines.append(f"- On held-out frames of that camera, wrong cells: paper's box step {metrics['box_wrong_cell_pct']:.1f} %, "
                     f"floor calibration {metrics['floor_wrong_cell_pct']:.1f} %; mean centre error "
                     f"{metrics['box_centre_err_mean_cm']:.2f} cm vs {metrics['floor_centre_err_mean_cm']:.2f} cm.")
    lines += ["", markdown_table(table11, floatfmt=".2f")]
    return "\n".join(lines) + "\n"
