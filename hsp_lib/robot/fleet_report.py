"""Notebook 09's section of ``results/paper_vs_kit.md``: several robots at once (the paper's future work).

Every kit number is read from the notebook's metrics and its per-robot table.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from ..kit.record import markdown_table


def fleet_section(table: pd.DataFrame, metrics: Mapping[str, Any]) -> str:
    """Notebook 09: several robots at once, the paper's future work."""
    for k in ("outcome", "robots", "reached", "blind_moves", "min_distance_cm", "stops_confirmed", "simulated"):
        if k not in metrics:
            raise KeyError(f"fleet report: metric {k!r} not recorded")
    lines = ["## Several robots at once (notebook 09; the paper's future work)", "",
             "- Paper: one robot at a time; several robots in one room are beyond it (its future work).",
             f"- Kit ({'simulated robots behind one pty, as behind one RF controller; rendered camera' if metrics['simulated'] else 'real robots and camera'}, "
             "cells and moves in floor cm through notebook 06's floor calibration): "
             f"{int(metrics['robots'])} robots, outcome **{metrics['outcome']}**, {int(metrics['reached'])} of "
             f"{int(metrics['robots'])} on their targets after {int(metrics['steps'])} lockstep steps "
             f"({int(metrics['replans'])} replans); moves without a fresh pose of that robot: {int(metrics['blind_moves'])}; "
             f"every stop confirmed from the robots' status: {bool(metrics['stops_confirmed'])}.",
             "- Planning: each robot's path is the trained HSP-DQN's (through the zone mapping with its own target); "
             "conflict-based search makes them conflict-free (a robot that has to give way waits).",
             f"- Closest two robots' true centres came during the run: {metrics['min_distance_cm']:.1f} cm "
             f"(plates touch below {2 * metrics.get('robot_radius_cm', 8.0):.0f} cm).",
             "", markdown_table(table, floatfmt=".2f")]
    return "\n".join(lines) + "\n"
