"""Rooms with obstacles in the paper's encoding: minigrid's Dynamic-Obstacles and SimpleCrossing rooms.

The kit's grid world (:mod:`hsp_lib.rl.gridworld`) is the empty room. This module adds four rooms,
each a named :class:`RoomSpec` in :data:`ROOMS`:

- ``dynamic-8x8`` / ``dynamic-16x16``: ``MiniGrid-Dynamic-Obstacles-8x8-v0`` / ``-16x16-v0``, the empty
  room with 4 / 8 balls that each move to a random free neighbouring cell every step. Moving forward
  into a ball *or a wall* ends the episode with reward -1 (minigrid checks the cell in front before
  the balls move). The static layout is the empty room; only the balls differ per seed.
- ``crossing-s9n1`` / ``crossing-s11n5``: ``MiniGrid-SimpleCrossingS9N1-v0`` (easy: one wall with one
  opening, 42 distinct layouts) and ``-S11N5-v0`` (hard: five walls, thousands of layouts). The wall
  layout is drawn from the reset seed; walls are static within an episode; bumping one is a no-op.

Encoding, as in the empty room: fully observable, minigrid's ``(object, colour, state)`` per cell,
the agent's cell ``(agent, red, dir)``, the outer wall stripped, flattened in ``[x][y][channel]``
order (``(size-2)**2 * 3`` values: 108 on 8x8, 588 on 16x16, 147 on S9, 243 on S11). Interior walls
read ``(wall, grey, 0)``, balls ``(ball, blue, 0)``.

A :class:`Layout` is a room's static walls for one seed. Start states, the cell distance to the goal
and the BFS optimum are functions of a layout: a start state is a free, non-goal cell *reachable from
the goal* times 4 directions (crossing rooms can wall off free cells the path to the goal never
enters; those are not start states). For dynamic obstacles the optimum is over the static layout, a
lower bound the balls can only lengthen.

The envs (:class:`HSPDynamicObstaclesEnv`, :class:`HSPCrossingEnv`) are minigrid's own classes with the
kit's start-state control, the three actions and the flat observation; the tests compare them step by
step with plain minigrid under a fully observable wrapper.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX
from minigrid.core.world_object import Wall
from minigrid.envs.crossing import CrossingEnv
from minigrid.envs.dynamicobstacles import DynamicObstaclesEnv

from .gridworld import AGENT, DIR_TO_VEC, EMPTY, GOAL, MAX_STEPS, N_ACTIONS, check_action

WALL = (OBJECT_TO_IDX["wall"], COLOR_TO_IDX["grey"], 0)
BALL = (OBJECT_TO_IDX["ball"], COLOR_TO_IDX["blue"], 0)

EVAL_SEED_BASE = 1_000_000
"""Evaluation seeds (held-out layouts, obstacle seeds) count up from here; training seeds lie below it."""


@dataclass(frozen=True)
class RoomSpec:
    """One room: its minigrid id, grid size (outer wall included), kind and generator parameters."""

    name: str
    minigrid_id: str
    size: int
    kind: str  # "empty", "dynamic" or "crossing"
    n_obstacles: int = 0  # dynamic: moving balls
    num_crossings: int = 0  # crossing: walls across the room
    n_eval_layouts: int = 0  # crossing: distinct layouts held out for evaluation


ROOMS: dict[str, RoomSpec] = {
    "empty-8x8": RoomSpec("empty-8x8", "MiniGrid-Empty-8x8-v0", 8, "empty"),
    "empty-16x16": RoomSpec("empty-16x16", "MiniGrid-Empty-16x16-v0", 16, "empty"),
    "dynamic-8x8": RoomSpec("dynamic-8x8", "MiniGrid-Dynamic-Obstacles-8x8-v0", 8, "dynamic", n_obstacles=4),
    "dynamic-16x16": RoomSpec("dynamic-16x16", "MiniGrid-Dynamic-Obstacles-16x16-v0", 16, "dynamic", n_obstacles=8),
    "crossing-s9n1": RoomSpec("crossing-s9n1", "MiniGrid-SimpleCrossingS9N1-v0", 9, "crossing",
                              num_crossings=1, n_eval_layouts=8),
    "crossing-s11n5": RoomSpec("crossing-s11n5", "MiniGrid-SimpleCrossingS11N5-v0", 11, "crossing",
                               num_crossings=5, n_eval_layouts=50),
}
"""The kit's rooms. S9N1 has 42 distinct layouts: 8 are held out, 34 remain for training."""

OBSTACLE_ROOMS = tuple(name for name, spec in ROOMS.items() if spec.kind != "empty")


def get_room(room: Any) -> RoomSpec:
    """The :class:`RoomSpec` of a room name (or the spec itself); a ValueError lists the names."""
    if isinstance(room, RoomSpec):
        return room
    if not isinstance(room, str) or room not in ROOMS:
        raise ValueError(f"unknown room {room!r}: use one of {', '.join(ROOMS)}")
    return ROOMS[room]


# ----------------------------------------------------------------------------- layouts
@dataclass(frozen=True, eq=False)
class Layout:
    """A room's static cells for one seed. ``walls[x, y]`` is True on every wall cell, the outer wall included."""

    room: str
    size: int
    walls: np.ndarray
    goal: tuple[int, int]
    seed: int | None = None

    @property
    def fingerprint(self) -> str:
        """A short hash of the wall cells: equal for equal layouts, whatever seed drew them."""
        return hashlib.sha1(np.ascontiguousarray(self.walls).tobytes()).hexdigest()[:16]

    @property
    def side(self) -> int:
        return self.size - 2


def _walls_of(grid, size: int) -> np.ndarray:
    walls = np.zeros((size, size), bool)
    for x in range(size):
        for y in range(size):
            walls[x, y] = isinstance(grid.get(x, y), Wall)
    return walls


def empty_layout(room: str | RoomSpec) -> Layout:
    """The empty room of the room's size (the static layout of the dynamic-obstacle rooms)."""
    spec = get_room(room)
    walls = np.zeros((spec.size, spec.size), bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    return Layout(spec.name, spec.size, walls, (spec.size - 2, spec.size - 2))


def check_seed(seed: Any, name: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ValueError(f"{name} {seed!r} must be a non-negative integer")
    return int(seed)


def layout(room: str | RoomSpec, seed: int = 0) -> Layout:
    """The static layout minigrid draws for ``seed`` (the seed does not matter for empty and dynamic rooms)."""
    spec = get_room(room)
    seed = check_seed(seed)
    if spec.kind != "crossing":
        return empty_layout(spec)
    env = CrossingEnv(size=spec.size, num_crossings=spec.num_crossings, obstacle_type=Wall)
    env.reset(seed=seed)
    return Layout(spec.name, spec.size, _walls_of(env.grid, spec.size), (spec.size - 2, spec.size - 2), seed)


def eval_layouts(room: str | RoomSpec) -> list[Layout]:
    """The crossing room's held-out evaluation layouts: the first ``n_eval_layouts`` *distinct* layouts
    drawn by seeds ``EVAL_SEED_BASE, EVAL_SEED_BASE + 1, ...`` (distinct by wall cells, not by seed)."""
    spec = get_room(room)
    if spec.kind != "crossing":
        raise ValueError(f"room {spec.name!r} has one static layout: held-out layouts are for crossing rooms")
    out: list[Layout] = []
    seen: set[str] = set()
    seed = EVAL_SEED_BASE
    while len(out) < spec.n_eval_layouts:
        lay = layout(spec, seed)
        if lay.fingerprint not in seen:
            seen.add(lay.fingerprint)
            out.append(lay)
        seed += 1
    return out


class TrainingLayouts:
    """Draws training layout seeds for a crossing room whose layouts are never a held-out one.

    ``draw(rng) -> (seed, layout)``: a seed below :data:`EVAL_SEED_BASE`, redrawn while its layout's
    wall cells equal a held-out layout's (on S9N1, 8 of the 42 layouts).
    """

    def __init__(self, room: str | RoomSpec):
        self.spec = get_room(room)
        self.held_out = {lay.fingerprint for lay in eval_layouts(self.spec)}

    def draw(self, rng: np.random.Generator, max_tries: int = 1000) -> tuple[int, Layout]:
        for _ in range(max_tries):
            seed = int(rng.integers(EVAL_SEED_BASE))
            lay = layout(self.spec, seed)
            if lay.fingerprint not in self.held_out:
                return seed, lay
        raise RuntimeError(f"no training layout of {self.spec.name} in {max_tries} draws")  # pragma: no cover


def eval_obstacle_seeds(n: int) -> list[int]:
    """Fixed seeds of the balls' placement and moves for evaluating a dynamic-obstacle room."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"number of obstacle seeds {n!r} must be a positive integer")
    return [EVAL_SEED_BASE + i for i in range(int(n))]


# ----------------------------------------------------------------------------- distances, start states, optimum
def cell_distance(lay: Layout) -> np.ndarray:
    """Shortest path length in cells (4-neighbour moves over free cells) from each cell to the goal.

    Int array ``[x, y]`` of shape (size, size); -1 on walls and on free cells the goal cannot reach.
    On the empty room this is the Manhattan distance to the goal.
    """
    dist = np.full((lay.size, lay.size), -1, np.int64)
    gx, gy = lay.goal
    dist[gx, gy] = 0
    frontier = [(gx, gy)]
    k = 0
    while frontier:
        k += 1
        nxt = []
        for x, y in frontier:
            for dx, dy in DIR_TO_VEC:
                u, v = x + int(dx), y + int(dy)
                if not lay.walls[u, v] and dist[u, v] < 0:
                    dist[u, v] = k
                    nxt.append((u, v))
        frontier = nxt
    return dist


def start_states(lay: Layout) -> np.ndarray:
    """Every start state of the layout, ``(x, y, dir)`` rows sorted by x, y, dir: each free non-goal cell
    reachable from the goal times 4 directions. On the empty room: :func:`gridworld.start_states`."""
    dist = cell_distance(lay)
    rows = [(x, y, d) for x in range(1, lay.size - 1) for y in range(1, lay.size - 1)
            if dist[x, y] > 0 for d in range(4)]
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


def as_triple(start: Any) -> tuple[int, int, int]:
    """``(x, y, dir)`` as three ints; a ValueError if it is not such a triple."""
    try:
        x, y, d = (int(v) for v in start)
    except (TypeError, ValueError):
        raise ValueError(f"start state {start!r} is not a triple (x, y, dir) of integers") from None
    return x, y, d


def check_start(lay: Layout, start: Any) -> tuple[int, int, int]:
    """Validate ``(x, y, dir)`` on a layout; a ValueError names what is wrong (wall, goal, cut off)."""
    x, y, d = as_triple(start)
    if not (0 <= d <= 3):
        raise ValueError(f"start direction {d} out of range: must be 0..3 (right, down, left, up)")
    where = f"the {lay.room} layout" + (f" of seed {lay.seed}" if lay.seed is not None else "")
    if not (1 <= x <= lay.size - 2 and 1 <= y <= lay.size - 2):
        raise ValueError(f"start cell ({x}, {y}) is on the outer wall or outside {where}")
    if lay.walls[x, y]:
        raise ValueError(f"start cell ({x}, {y}) is a wall in {where}")
    if (x, y) == lay.goal:
        raise ValueError(f"start cell ({x}, {y}) is the goal")
    if _distance_of(lay)[x, y] < 0:
        raise ValueError(f"start cell ({x}, {y}) cannot reach the goal in {where}")
    return x, y, d


_DISTANCES: dict[tuple[str, tuple[int, int]], np.ndarray] = {}


def _distance_of(lay: Layout) -> np.ndarray:
    """:func:`cell_distance` of ``lay``, cached by its wall cells and goal (read-only; the last 1024
    layouts): a batch of starts on one layout runs the search once."""
    key = (lay.fingerprint, lay.goal)
    dist = _DISTANCES.get(key)
    if dist is None:
        if len(_DISTANCES) >= 1024:
            _DISTANCES.pop(next(iter(_DISTANCES)))
        dist = _DISTANCES[key] = cell_distance(lay)
        dist.flags.writeable = False
    return dist


def transition_table(lay: Layout, walls_collide: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic dynamics of the static layout over :func:`start_states`.

    Returns ``(next_index, reaches_goal, collides)``, each (N, 3): the row after each action (-1 where it
    enters the goal or collides), whether it enters the goal, and whether it is forward into a wall and
    ``walls_collide`` (the dynamic-obstacle rooms' rule; the crossing rooms' bump is a no-op).
    """
    s = start_states(lay)
    index = {tuple(r): i for i, r in enumerate(s.tolist())}
    nxt = np.full((len(s), 3), -1, np.int64)
    goal = np.zeros((len(s), 3), bool)
    hit = np.zeros((len(s), 3), bool)
    for i, (x, y, d) in enumerate(s.tolist()):
        nxt[i, 0] = index[(x, y, (d - 1) % 4)]
        nxt[i, 1] = index[(x, y, (d + 1) % 4)]
        fx, fy = x + int(DIR_TO_VEC[d, 0]), y + int(DIR_TO_VEC[d, 1])
        if (fx, fy) == lay.goal:
            goal[i, 2] = True
        elif lay.walls[fx, fy]:
            if walls_collide:
                hit[i, 2] = True
            else:
                nxt[i, 2] = i
        else:
            nxt[i, 2] = index[(fx, fy, d)]
    return nxt, goal, hit


def optimal_steps(lay: Layout) -> np.ndarray:
    """Fewest actions from each start state (order of :func:`start_states`) to the goal over the static
    layout (value iteration to the fixed point; walls are never on a shortest path, so their rule does not matter)."""
    nxt, goal, _ = transition_table(lay)
    inf = np.iinfo(np.int64).max // 4
    dist = np.full(len(nxt), inf, np.int64)
    while True:
        via = np.where(nxt >= 0, dist[np.maximum(nxt, 0)], inf) + 1
        via = np.where(goal, 1, via)
        new = np.minimum(dist, via.min(1))
        if (new == dist).all():
            break
        dist = new
    if (dist >= inf).any():  # pragma: no cover - start states are reachable by construction
        raise RuntimeError("BFS left start states unreached")
    return dist


def optimal_actions(lay: Layout) -> np.ndarray:
    """Boolean (N, 3): which actions lie on a shortest path from each start state (over the static layout)."""
    nxt, goal, _ = transition_table(lay)
    dist = optimal_steps(lay)
    via = np.where(goal, 1, np.where(nxt >= 0, dist[np.maximum(nxt, 0)] + 1, np.iinfo(np.int64).max))
    return via == dist[:, None]


# ----------------------------------------------------------------------------- observations
def obs_size(lay_or_room: Layout | str | RoomSpec) -> int:
    size = lay_or_room.size if isinstance(lay_or_room, Layout) else get_room(lay_or_room).size
    return (size - 2) ** 2 * 3


def base_obs(lay: Layout) -> np.ndarray:
    """The flat observation of the layout without agent or balls (walls, goal, empty cells)."""
    n = lay.side
    img = np.empty((n, n, 3), np.uint8)
    img[:] = EMPTY
    img[lay.walls[1:-1, 1:-1]] = WALL
    img[lay.goal[0] - 1, lay.goal[1] - 1] = GOAL
    return img.reshape(-1)


def encode(lay: Layout, state: Any, balls: Any = ()) -> np.ndarray:
    """Flat observation of the agent at ``state = (x, y, dir)`` with balls at ``balls`` (cells)."""
    n = lay.side
    img = base_obs(lay).reshape(n, n, 3).copy()
    for bx, by in balls:
        img[int(bx) - 1, int(by) - 1] = BALL
    x, y, d = (int(v) for v in state)
    img[x - 1, y - 1] = (*AGENT, d)
    return img.reshape(-1)


def _flat_obs(env) -> np.ndarray:
    full = env.grid.encode()
    full[env.agent_pos[0]][env.agent_pos[1]] = np.array([OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"], env.agent_dir])
    return full[1:-1, 1:-1].reshape(-1).astype(np.uint8)


def check_max_steps(max_steps: Any) -> int:
    """``max_steps`` as a positive int; a ValueError naming it otherwise."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps {max_steps!r} must be a positive integer")
    return int(max_steps)


def _reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
    options = dict(options or {})
    unknown = set(options) - {"start_state"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}: use 'start_state'")
    return options


# ----------------------------------------------------------------------------- the envs
class HSPDynamicObstaclesEnv(DynamicObstaclesEnv):
    """minigrid's Dynamic-Obstacles room with the kit's encoding and start-state control.

    ## Action Space
    ``Discrete(3)``: 0 turn left, 1 turn right, 2 forward. Anything else raises ValueError.

    ## Observation Space
    ``Box(0, 255, ((size-2)**2 * 3,), uint8)``: the full grid, outer wall stripped (module doc).

    ## Starting State
    ``reset(options={"start_state": (x, y, dir)})``, else the constructor's ``start_state``, else
    minigrid's own uniform placement (``agent_start_pos=None``). The balls are then placed by the
    reset seed, avoiding the agent, exactly as minigrid places them.

    ## Rewards and Termination
    minigrid's: ``1 - 0.9 * step_count / max_steps`` on entering the goal; -1 and terminated on
    moving forward into a ball or a wall; truncated at ``max_steps`` (the kit's 50 by default, where
    minigrid's own default is ``4 * size**2``).
    """

    def __init__(self, room: str | RoomSpec = "dynamic-16x16", start_state: Any = None, max_steps: int = MAX_STEPS,
                 render_mode: str | None = None):
        spec = get_room(room)
        if spec.kind != "dynamic":
            raise ValueError(f"room {spec.name!r} is not a dynamic-obstacle room: use one of "
                             f"{', '.join(n for n, s in ROOMS.items() if s.kind == 'dynamic')}")
        self.spec_room, self.layout = spec, empty_layout(spec)
        self._start = check_start(self.layout, start_state) if start_state is not None else None
        super().__init__(size=spec.size, agent_start_pos=None, n_obstacles=spec.n_obstacles,
                         max_steps=check_max_steps(max_steps), render_mode=render_mode)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(0, 255, (obs_size(spec),), dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = _reset_options(options)
        start = options.get("start_state")
        start = check_start(self.layout, start) if start is not None else self._start
        if start is None:
            self.agent_start_pos = None
        else:
            self.agent_start_pos, self.agent_start_dir = (start[0], start[1]), start[2]
        return super().reset(seed=seed)

    def step(self, action):
        return super().step(check_action(action))

    def gen_obs(self):
        return _flat_obs(self)

    @property
    def state(self) -> tuple[int, int, int]:
        return int(self.agent_pos[0]), int(self.agent_pos[1]), int(self.agent_dir)

    @property
    def balls(self) -> list[tuple[int, int]]:
        """The balls' cells."""
        out = []
        for b in self.obstacles:
            assert b.cur_pos is not None, "minigrid places every ball at reset"
            out.append((int(b.cur_pos[0]), int(b.cur_pos[1])))
        return out


class HSPCrossingEnv(CrossingEnv):
    """minigrid's SimpleCrossing room (walls) with the kit's encoding and start-state control.

    The reset seed draws the wall layout exactly as minigrid does; the start state is then
    ``reset(options={"start_state": ...})``, else the constructor's ``start_state``, else uniform over
    the layout's start states (drawn with the same seeded generator, after the layout). A start on a
    wall, the goal or a cell cut off from the goal raises ValueError naming the layout's seed.
    Rewards and termination are minigrid's (no penalty; a bump into a wall is a no-op), truncated at
    ``max_steps`` (the kit's 50 by default; minigrid's ``4 * size**2``). Three actions; flat observation.
    """

    def __init__(self, room: str | RoomSpec = "crossing-s9n1", start_state: Any = None, max_steps: int = MAX_STEPS,
                 render_mode: str | None = None):
        spec = get_room(room)
        if spec.kind != "crossing":
            raise ValueError(f"room {spec.name!r} is not a crossing room: use one of "
                             f"{', '.join(n for n, s in ROOMS.items() if s.kind == 'crossing')}")
        self.spec_room = spec
        self._start = None if start_state is None else as_triple(start_state)
        self._episode_start: tuple[int, int, int] | None = None
        self._seed: int | None = None
        self.layout: Layout | None = None
        super().__init__(size=spec.size, num_crossings=spec.num_crossings, obstacle_type=Wall,
                         max_steps=check_max_steps(max_steps), render_mode=render_mode)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(0, 255, (obs_size(spec),), dtype=np.uint8)

    def _gen_grid(self, width, height):
        super()._gen_grid(width, height)  # the walls from self.np_random; the agent at (1, 1) facing right
        spec = self.spec_room
        self.layout = Layout(spec.name, spec.size, _walls_of(self.grid, spec.size), (width - 2, height - 2), self._seed)
        if self._episode_start is not None:
            x, y, d = check_start(self.layout, self._episode_start)
        else:
            pool = start_states(self.layout)
            x, y, d = (int(v) for v in pool[self.np_random.integers(len(pool))])
        self.agent_pos, self.agent_dir = np.array((x, y)), d

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = _reset_options(options)
        start = options.get("start_state")
        self._episode_start = as_triple(start) if start is not None else self._start
        self._seed = check_seed(seed) if seed is not None else None
        return super().reset(seed=seed)

    def step(self, action):
        return super().step(check_action(action))

    def gen_obs(self):
        return _flat_obs(self)

    @property
    def state(self) -> tuple[int, int, int]:
        return int(self.agent_pos[0]), int(self.agent_pos[1]), int(self.agent_dir)


def make_env(room: str | RoomSpec, **kwargs):
    """The kit's env of a room (the empty rooms: :class:`hsp_lib.rl.gridworld.HSPEmptyEnv`)."""
    spec = get_room(room)
    if spec.kind == "dynamic":
        return HSPDynamicObstaclesEnv(spec.name, **kwargs)
    if spec.kind == "crossing":
        return HSPCrossingEnv(spec.name, **kwargs)
    from .gridworld import HSPEmptyEnv

    return HSPEmptyEnv(size=spec.size, **kwargs)


def minigrid_env(room: str | RoomSpec, max_steps: int = MAX_STEPS, **kwargs) -> gym.Env:
    """Plain minigrid's env of the room (no kit code), with ``max_steps`` (the kit's 50 by default)."""
    spec = get_room(room)
    return gym.make(spec.minigrid_id, max_steps=check_max_steps(max_steps), **kwargs)
