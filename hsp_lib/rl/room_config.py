"""The config of one training run in a room with obstacles: :class:`RoomConfig`.

A :class:`~hsp_lib.rl.agent.DQNConfig` with two more fields, ``room`` (one of
:data:`hsp_lib.rl.rooms.OBSTACLE_ROOMS`) and ``eval_obstacle_seeds`` (the fixed obstacle seeds of the
run's final evaluation in a dynamic room). ``size`` must be the room's grid size (9 and 11 for the
crossing rooms); every other field means what it means in the empty room and is checked by
:class:`DQNConfig`'s own rules. The room trainer (:mod:`hsp_lib.rl.room_training`) supports the
batched loss readings (``sum``, ``mean``, ``keras_batched``) with epsilon outside the root of RMSprop;
the literal per-sample Keras reading and ``rms_eps_in_sqrt`` are refused with the field's name.

A run folder's ``config.json`` holding ``room`` is read back as a :class:`RoomConfig`
(:func:`hsp_lib.rl.rundir.read_config`); a ``RoomConfig`` never equals a ``DQNConfig``, so a folder of one
is never taken for the other.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .agent import DQNConfig
from .checks import check_fields

ROOM_ALGORITHMS = ("dqn", "hsp-dqn", "hsp-gated", "reverse")
"""The algorithms of a room run: uniform starts, distance levels on the paper's schedule, gated distance
levels, and the reverse curriculum (:func:`hsp_lib.rl.samplers.make_room_sampler`)."""
UNSUPPORTED = {"loss_reduction": ("keras_per_sample",), "rms_eps_in_sqrt": (True,)}
"""Values of the empty-room trainer the room trainer does not implement (field -> refused values)."""


@dataclass
class RoomConfig(DQNConfig):
    """Hyperparameters of one run in a room with obstacles (see the module docstring)."""

    room: str = "dynamic-16x16"
    """The room: ``dynamic-8x8``, ``dynamic-16x16``, ``crossing-s9n1`` or ``crossing-s11n5``."""
    eval_obstacle_seeds: int = 10
    """Dynamic rooms: the final greedy evaluation runs every start under the first this many fixed
    obstacle seeds (:func:`hsp_lib.rl.rooms.eval_obstacle_seeds`). Crossing rooms evaluate on the
    held-out layouts instead and ignore it."""

    def validate(self) -> None:
        from . import rooms

        def fail(name: str, what: str):
            raise ValueError(f"RoomConfig field {name!r} = {getattr(self, name)!r}: {what}")

        check_fields(type(self), dataclasses.asdict(self), "RoomConfig")
        if self.room not in rooms.OBSTACLE_ROOMS:
            fail("room", f"must be one of {', '.join(map(repr, rooms.OBSTACLE_ROOMS))}")
        spec = rooms.get_room(self.room)
        if self.size != spec.size:
            fail("size", f"must be {spec.size}, the grid size of room {self.room!r}")
        if self.algorithm not in ROOM_ALGORITHMS:
            fail("algorithm", f"must be one of {', '.join(map(repr, ROOM_ALGORITHMS))} in a room")
        for name, refused in UNSUPPORTED.items():
            if getattr(self, name) in refused:
                fail(name, "not implemented by the room trainer (hsp_lib.rl.room_training)")
        if isinstance(self.eval_obstacle_seeds, bool) or self.eval_obstacle_seeds < 1:
            fail("eval_obstacle_seeds", "must be a positive integer")
        # every other field by DQNConfig's rules (on the empty room of a size it knows)
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(DQNConfig)}
        d.update(size=16, algorithm="dqn")
        try:
            DQNConfig(**d)
        except ValueError as exc:
            raise ValueError(str(exc).replace("DQNConfig field", "RoomConfig field")) from None


def room_config(room: str, **fields) -> RoomConfig:
    """A :class:`RoomConfig` of ``room`` with its grid size filled in; ``fields`` as in :class:`DQNConfig`."""
    from . import rooms

    return RoomConfig(room=room, size=rooms.get_room(room).size, **fields)


def is_room_config(cfg: object) -> bool:
    """Whether ``cfg`` is a :class:`RoomConfig` (a run in a room with obstacles)."""
    return isinstance(cfg, RoomConfig)
