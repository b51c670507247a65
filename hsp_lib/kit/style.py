"""One look for the kit's figures and prose: a colour and a printed name per algorithm, the same in
every notebook and in the study's plots (DQN red, HSP-DQN blue, HSP-gated green)."""
from __future__ import annotations

ALGORITHM_COLORS: dict[str, str] = {"dqn": "tab:red", "hsp-dqn": "tab:blue", "hsp-gated": "tab:green"}
"""Matplotlib colour of each algorithm (``DQNConfig.algorithm``) in every figure."""

ALGORITHM_NAMES: dict[str, str] = {"dqn": "DQN", "hsp-dqn": "HSP-DQN", "hsp-gated": "HSP-gated"}
"""Each algorithm as the kit's sentences and legends write it."""
