"""The trainer for a room: the kit's population trainer on the empty rooms; the obstacle rooms are refused
with the reason (:func:`hsp_lib.rl.rooms.check_trainable`)."""
from __future__ import annotations

from . import rooms
from .training import PopulationTrainer


def make_trainer(room: str | rooms.RoomSpec, configs: list, out_dirs: list, device: str = "cpu"):
    """A :class:`~hsp_lib.rl.training.PopulationTrainer` for the room: the empty rooms only (each config's
    ``size`` must be the room's); the obstacle rooms raise :func:`check_trainable`'s error."""
    spec = rooms.check_trainable(room)
    for cfg in configs:
        if cfg.size != spec.size:
            raise ValueError(f"DQNConfig field 'size' = {cfg.size} does not fit room {spec.name!r} ({spec.size}x{spec.size})")
    return PopulationTrainer(configs, out_dirs, device=device)
