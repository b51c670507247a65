"""The grid world of the paper: MiniGrid-Empty 8x8 and 16x16 as Section 2 uses them.

Coordinates are minigrid's: cell ``(x, y)`` with x to the right and y down, the outer wall at
0 and ``size - 1``, so the agent lives on ``1..size-2`` and the goal sits at ``(size-2, size-2)``,
the bottom-right corner. Directions are minigrid's: 0 right (+x), 1 down (+y), 2 left, 3 up.
A *start state* is the triple ``(x, y, dir)``.

The observation (Section 2.1, Figure 3) is minigrid's full-grid encoding ``(object, colour, state)``
per cell, the agent's cell holding ``(agent, red, dir)``, with the outer wall removed and flattened
in minigrid's ``[x][y][channel]`` order: value ``((x-1)*(size-2) + (y-1))*3 + channel``. That gives
108 values on 8x8 and 588 on 16x16. (The paper does not print the order; this is what
``image[1:-1, 1:-1].flatten()`` of minigrid's ``FullyObsWrapper`` gives, and the order does not
matter to an MLP as long as training and use agree.)
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX
from minigrid.core.grid import Grid
from minigrid.core.world_object import Goal
from minigrid.envs.empty import EmptyEnv

SIZES = (8, 16)
MAX_STEPS = 50
ACTIONS = {0: "turn left", 1: "turn right", 2: "forward"}
N_ACTIONS = 3
DIR_NAMES = {0: "right", 1: "down", 2: "left", 3: "up"}
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)

EMPTY = (OBJECT_TO_IDX["empty"], 0, 0)
GOAL = (OBJECT_TO_IDX["goal"], COLOR_TO_IDX["green"], 0)
AGENT = (OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"])  # + direction as the state channel

ENV_IDS = {8: "HSP-Empty-8x8-v0", 16: "HSP-Empty-16x16-v0"}


# ----------------------------------------------------------------------------- validation
def check_size(size: Any) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or int(size) not in SIZES:
        raise ValueError(f"unsupported grid size {size!r}: the kit supports {SIZES}")
    return int(size)


def goal_cell(size: int) -> tuple[int, int]:
    size = check_size(size)
    return size - 2, size - 2


def check_start(size: int, start: Any) -> tuple[int, int, int]:
    """Validate one start state ``(x, y, dir)``; a ValueError names what is wrong."""
    size = check_size(size)
    try:
        x, y, d = (int(v) for v in start)
    except (TypeError, ValueError):
        raise ValueError(f"start state {start!r} is not a triple (x, y, dir) of integers") from None
    if not (0 <= d <= 3):
        raise ValueError(f"start direction {d} out of range: must be 0..3 (right, down, left, up)")
    if not (1 <= x <= size - 2 and 1 <= y <= size - 2):
        raise ValueError(f"start cell ({x}, {y}) is on the wall or outside the {size}x{size} grid")
    if (x, y) == goal_cell(size):
        raise ValueError(f"start cell ({x}, {y}) is the goal")
    return x, y, d


def check_action(action: Any) -> int:
    if isinstance(action, (bool, np.bool_)):
        raise ValueError(f"action {action!r} is not an integer 0..2")
    try:
        a = int(action)
    except (TypeError, ValueError):
        raise ValueError(f"action {action!r} is not an integer 0..2") from None
    if a != action or a not in ACTIONS:
        raise ValueError(f"action {action!r} out of range: must be 0 (left), 1 (right) or 2 (forward)")
    return a


# ----------------------------------------------------------------------------- start states
def obs_size(size: int) -> int:
    n = check_size(size) - 2
    return n * n * 3


def obs_index(size: int, x: int, y: int, channel: int) -> int:
    """Position of cell ``(x, y)``'s channel (0 object, 1 colour, 2 state) in the flat observation."""
    n = check_size(size) - 2
    return ((x - 1) * n + (y - 1)) * 3 + channel


def start_states(size: int) -> np.ndarray:
    """Every start state of the grid: each non-goal interior cell times 4 directions.

    Returns an int array of shape (N, 3) of ``(x, y, dir)``, sorted by x, then y, then dir:
    140 rows on 8x8, 780 on 16x16.
    """
    size = check_size(size)
    g = goal_cell(size)
    rows = [
        (x, y, d)
        for x in range(1, size - 1)
        for y in range(1, size - 1)
        if (x, y) != g
        for d in range(4)
    ]
    return np.array(rows, dtype=np.int64)


def region_start_states(size: int, side: int) -> np.ndarray:
    """Start states inside the ``side x side`` square of cells anchored at the goal corner.

    ``side`` counts interior cells and includes the goal's row and column, so a 3x3 region holds
    8 cells besides the goal (32 start states) and ``side = size - 2`` is the whole grid.
    """
    size = check_size(size)
    if isinstance(side, bool) or not isinstance(side, (int, np.integer)) or not 2 <= side <= size - 2:
        raise ValueError(f"region side {side!r} out of range: must be 2..{size - 2} on a {size}x{size} grid")
    s = start_states(size)
    lo = size - 1 - int(side)
    return s[(s[:, 0] >= lo) & (s[:, 1] >= lo)]


def state_index(size: int, states: np.ndarray) -> np.ndarray:
    """Row of each ``(x, y, dir)`` in :func:`start_states` (vectorised)."""
    size = check_size(size)
    states = np.asarray(states, dtype=np.int64).reshape(-1, 3)
    n = size - 2
    x, y, d = states[:, 0] - 1, states[:, 1] - 1, states[:, 2]
    cell = x * n + y
    goal = (n - 1) * n + (n - 1)
    cell = cell - (cell > goal)  # the goal cell is skipped (it is the last one anyway)
    return cell * 4 + d


# ----------------------------------------------------------------------------- BFS optimum
def transition_table(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic dynamics over all start states.

    Returns ``(next_index, reaches_goal)``, both of shape (N, 3): the row in :func:`start_states`
    after each action (-1 where the action enters the goal) and whether it enters the goal.
    """
    size = check_size(size)
    s = start_states(size)
    x, y, d = s[:, 0], s[:, 1], s[:, 2]
    nxt = np.empty((len(s), 3), dtype=np.int64)
    goal = np.zeros((len(s), 3), dtype=bool)
    nxt[:, 0] = state_index(size, np.stack([x, y, (d - 1) % 4], 1))
    nxt[:, 1] = state_index(size, np.stack([x, y, (d + 1) % 4], 1))
    fx, fy = x + DIR_TO_VEC[d, 0], y + DIR_TO_VEC[d, 1]
    wall = (fx < 1) | (fx > size - 2) | (fy < 1) | (fy > size - 2)
    gx, gy = goal_cell(size)
    goal[:, 2] = (fx == gx) & (fy == gy)
    mx, my = np.where(wall, x, fx), np.where(wall, y, fy)
    fwd = np.full(len(s), -1, dtype=np.int64)
    ok = ~goal[:, 2]
    fwd[ok] = state_index(size, np.stack([mx[ok], my[ok], d[ok]], 1))
    nxt[:, 2] = fwd
    return nxt, goal


def optimal_steps(size: int) -> np.ndarray:
    """Shortest number of actions from every start state to the goal (breadth-first search).

    Returned in the order of :func:`start_states`. This is the physical limit the agents' path
    lengths are compared against.
    """
    nxt, goal = transition_table(size)
    n = len(nxt)
    dist = np.full(n, -1, dtype=np.int64)
    # Layered BFS backwards from the goal: layer 1 are states with an action entering the goal.
    frontier = np.flatnonzero(goal.any(1))
    dist[frontier] = 1
    preds: list[list[int]] = [[] for _ in range(n)]
    for s in range(n):
        for a in range(3):
            t = nxt[s, a]
            if t >= 0 and t != s:
                preds[t].append(s)
    level = 1
    while len(frontier):
        level += 1
        new = []
        for t in frontier:
            for s in preds[t]:
                if dist[s] < 0:
                    dist[s] = level
                    new.append(s)
        frontier = np.array(new, dtype=np.int64)
    if (dist < 0).any():  # pragma: no cover - the empty room is connected
        raise RuntimeError("BFS left start states unreached")
    return dist


def success_reward(steps: int | np.ndarray, max_steps: int = MAX_STEPS):
    """minigrid's reward on reaching the goal after ``steps`` actions (equation 1)."""
    return 1 - 0.9 * (np.asarray(steps) / max_steps)


# ----------------------------------------------------------------------------- the env
class HSPEmptyEnv(EmptyEnv):
    """MiniGrid-Empty as the paper uses it, with a controllable start state.

    ## Description
    minigrid's ``EmptyEnv`` (an empty room, the green goal in the bottom-right corner) of size 8 or
    16, with only the three actions the paper uses, ``max_steps=50`` and a flat full-grid
    observation without the outer wall. The start state is a constructor argument or a reset
    option, so the hierarchical curriculum can choose where each episode begins.

    ## Action Space
    ``Discrete(3)``: 0 turn left, 1 turn right, 2 move forward. Anything else raises ValueError.

    ## Observation Space
    ``Box(0, 255, ((size-2)**2 * 3,), uint8)``: 108 values on 8x8, 588 on 16x16 (see module doc).

    ## Starting State
    In order of precedence: ``reset(options={"start_state": (x, y, dir)})``,
    ``reset(options={"start_states": array (N, 3)})`` (one drawn uniformly with ``self.np_random``),
    then the constructor's ``start_state`` or ``start_states``; with none of these, uniform over all
    start states (every non-goal cell times 4 directions). A start on a wall or the goal, or a
    direction outside 0..3, raises ValueError.

    ## Rewards
    ``1 - 0.9 * step_count / max_steps`` on reaching the goal, 0 otherwise (minigrid's, equation 1).

    ## Termination
    Terminated when the agent enters the goal; truncated when ``step_count`` reaches ``max_steps``
    (both flags on the 50th step if it enters the goal then, as minigrid does).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        size: int = 16,
        start_state: tuple[int, int, int] | None = None,
        start_states: np.ndarray | None = None,
        max_steps: int = MAX_STEPS,
        render_mode: str | None = None,
        **kwargs,
    ):
        size = check_size(size)
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps {max_steps!r} must be a positive integer")
        self.size = size
        self._start = check_start(size, start_state) if start_state is not None else None
        self._start_set = self._check_set(start_states) if start_states is not None else start_states_cache(size)
        self._episode_start: tuple[int, int, int] | None = None
        # agent_start_pos=None: minigrid's own random placement is replaced by _gen_grid below.
        super().__init__(size=size, agent_start_pos=None, max_steps=int(max_steps), render_mode=render_mode, **kwargs)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(0, 255, (obs_size(size),), dtype=np.uint8)

    def _check_set(self, states) -> np.ndarray:
        arr = np.asarray(states)
        if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
            raise ValueError(f"start_states must be a non-empty (N, 3) array of (x, y, dir), got shape {arr.shape}")
        for row in arr:
            check_start(self.size, row)
        return arr.astype(np.int64)

    # minigrid calls this from reset()
    def _gen_grid(self, width, height):
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        self.put_obj(Goal(), width - 2, height - 2)
        assert self._episode_start is not None, "reset() sets the episode's start before minigrid calls _gen_grid"
        x, y, d = self._episode_start
        self.agent_pos = (x, y)
        self.agent_dir = d
        self.mission = "get to the green goal square"

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        unknown = set(options) - {"start_state", "start_states"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: use 'start_state' or 'start_states'")
        # Seed first so that drawing from the start set uses this episode's generator.
        gym.Env.reset(self, seed=seed)
        if options.get("start_state") is not None:
            start = check_start(self.size, options["start_state"])
        else:
            pool = self._check_set(options["start_states"]) if options.get("start_states") is not None else None
            if pool is None and self._start is not None:
                start = self._start
            else:
                pool = self._start_set if pool is None else pool
                x, y, d = (int(v) for v in pool[self.np_random.integers(len(pool))])
                start = (x, y, d)
        self._episode_start = start
        # seed=None here: the generator was seeded above and must not be reseeded.
        return super().reset(seed=None)

    def step(self, action):
        return super().step(check_action(action))

    def gen_obs(self):
        return encode_state(self.size, self.agent_pos, self.agent_dir)

    @property
    def state(self) -> tuple[int, int, int]:
        """The agent's current ``(x, y, dir)``."""
        return int(self.agent_pos[0]), int(self.agent_pos[1]), int(self.agent_dir)


_START_CACHE: dict[int, np.ndarray] = {}


def start_states_cache(size: int) -> np.ndarray:
    if size not in _START_CACHE:
        _START_CACHE[size] = start_states(size)
        _START_CACHE[size].setflags(write=False)
    return _START_CACHE[size]


def encode_state(size: int, pos, direction: int) -> np.ndarray:
    """Flat observation of the agent at ``pos`` facing ``direction`` (the goal at its corner)."""
    n = size - 2
    img = np.empty((n, n, 3), dtype=np.uint8)
    img[:] = EMPTY
    img[n - 1, n - 1] = GOAL
    img[pos[0] - 1, pos[1] - 1] = (*AGENT, direction)
    return img.reshape(-1)


def minigrid_full_obs(env: EmptyEnv) -> np.ndarray:
    """The same observation computed the minigrid way (``FullyObsWrapper`` encoding, walls stripped).

    Independent of :func:`encode_state`; the tests compare the two.
    """
    u: Any = env.unwrapped
    full = u.grid.encode()
    full[u.agent_pos[0]][u.agent_pos[1]] = np.array([OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"], u.agent_dir])
    return full[1:-1, 1:-1].reshape(-1).astype(np.uint8)


def make(size: int, **kwargs) -> HSPEmptyEnv:
    """``gymnasium.make`` of the registered id for ``size`` (with the usual wrappers)."""
    return gym.make(ENV_IDS[check_size(size)], **kwargs)  # type: ignore[return-value]  # a wrapped HSPEmptyEnv


for _size, _id in ENV_IDS.items():
    if _id not in gym.registry:
        gym.register(_id, entry_point="hsp_lib.rl.gridworld:HSPEmptyEnv", kwargs={"size": _size}, max_episode_steps=None)
