"""Every start sampler by its algorithm's name: the paper's (:mod:`~hsp_lib.rl.curriculum`), the distance
levels of the rooms (:mod:`~hsp_lib.rl.distance_curriculum`) and the reverse curriculum
(:mod:`~hsp_lib.rl.reverse_curriculum`). The one module that imports them all, so none of them imports
another's dispatch."""
from __future__ import annotations

from . import rooms
from .curriculum import StartSampler, check_size
from .curriculum import make_sampler as paper_sampler
from .distance_curriculum import ROOM_ALGORITHMS, DistanceGatedSampler, DistanceScheduleSampler, RoomSampler, RoomUniformSampler
from .reverse_curriculum import ReverseCurriculumSampler


def make_sampler(size: int, algorithm: str, threshold: float = 0.9, window: int = 100) -> StartSampler:
    """The trainer's sampler of ``algorithm`` on the empty room of ``size``: the paper's (``dqn``, ``hsp-dqn``,
    ``hsp-gated``) or, beyond the paper, the rooms' samplers on the empty room (``hsp-distance``,
    ``hsp-distance-gated``, ``reverse``)."""
    if algorithm in ("hsp-distance", "hsp-distance-gated", "reverse"):
        room = f"empty-{check_size(size)}x{size}"
        return make_room_sampler(room, {"hsp-distance": "hsp-dqn", "hsp-distance-gated": "hsp-gated"}.get(algorithm, algorithm),
                                 threshold=threshold, window=window)
    return paper_sampler(size, algorithm, threshold, window)


def make_room_sampler(room: str | rooms.RoomSpec, algorithm: str, threshold: float = 0.9, window: int = 100,
                      **reverse_kwargs) -> RoomSampler:
    """The start sampler of ``algorithm`` on ``room``: uniform (``dqn``), distance levels on the paper's
    schedule (``hsp-dqn``) or gated (``hsp-gated``), or the reverse curriculum (``reverse``, keyword
    arguments passed on to :class:`~hsp_lib.rl.reverse_curriculum.ReverseCurriculumSampler`)."""
    if reverse_kwargs and algorithm != "reverse":
        raise ValueError(f"options {sorted(reverse_kwargs)} are the reverse curriculum's, not {algorithm!r}'s")
    if algorithm == "dqn":
        return RoomUniformSampler(room)
    if algorithm == "hsp-dqn":
        return DistanceScheduleSampler(room)
    if algorithm == "hsp-gated":
        return DistanceGatedSampler(room, threshold=threshold, window=window)
    if algorithm == "reverse":
        return ReverseCurriculumSampler(room, **reverse_kwargs)
    raise ValueError(f"unknown algorithm {algorithm!r}: use one of {', '.join(map(repr, ROOM_ALGORITHMS))}")
