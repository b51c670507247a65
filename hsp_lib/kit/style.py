"""One look for the kit's figures and prose: a colour and a printed name per algorithm, the same in
every notebook and in the study's plots, and one pair of colours for an outcome. The colours are the
Okabe-Ito palette, told apart with any of the common colour-vision deficiencies (DQN vermilion,
HSP-DQN blue, HSP-gated bluish green; success blue, failure orange)."""
from __future__ import annotations

ALGORITHM_COLORS: dict[str, str] = {"dqn": "#D55E00", "hsp-dqn": "#0072B2", "hsp-gated": "#009E73"}
"""Matplotlib colour of each algorithm (``DQNConfig.algorithm``) in every figure."""

ALGORITHM_NAMES: dict[str, str] = {"dqn": "DQN", "hsp-dqn": "HSP-DQN", "hsp-gated": "HSP-gated"}
"""Each algorithm as the kit's sentences and legends write it."""

OUTCOME_COLORS: dict[str, str] = {"success": "#0072B2", "failure": "#E69F00", "undecided": "#999999"}
"""An outcome (a start state reached or not, an ordering that holds or not) in every figure."""


def outcome_cmap():
    """A two-colour map for 0 (failure) .. 1 (success) images, NaN left blank."""
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("hsp-outcome", [OUTCOME_COLORS["failure"], OUTCOME_COLORS["success"]])
    cmap.set_bad(alpha=0)
    return cmap
