"""Rooms with obstacles: the kit's encoding side by side with plain minigrid, layouts, start states, BFS."""
from collections import deque
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from minigrid.envs import CrossingEnv, DynamicObstaclesEnv
from minigrid.wrappers import FullyObsWrapper

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import room_training
from hsp_lib.rl import rooms as R


def stripped(obs):
    return obs["image"][1:-1, 1:-1].reshape(-1)


def reference_dynamic(room, start):
    spec = R.get_room(room)
    x, y, d = start
    return FullyObsWrapper(DynamicObstaclesEnv(size=spec.size, n_obstacles=spec.n_obstacles, agent_start_pos=(x, y),
                                               agent_start_dir=d, max_steps=50))


@pytest.mark.parametrize("room,n_obs", [("dynamic-8x8", 108), ("dynamic-16x16", 588), ("crossing-s9n1", 147),
                                        ("crossing-s11n5", 243)])
def test_spaces(room, n_obs):
    env = R.make_env(room)
    assert env.observation_space.shape == (n_obs,) and R.obs_size(room) == n_obs
    assert env.action_space.n == 3 and env.max_steps == 50
    obs, _ = env.reset(seed=0)
    assert obs.shape == (n_obs,) and env.observation_space.contains(obs)


@pytest.mark.parametrize("room", ["dynamic-8x8", "crossing-s9n1"])
def test_check_env(room):
    check_env(R.make_env(room), skip_render_check=True)


def test_dynamic_start_states_are_the_empty_rooms():
    for room, size in (("dynamic-8x8", 8), ("dynamic-16x16", 16)):
        lay = R.layout(room, 123)
        np.testing.assert_array_equal(R.start_states(lay), gw.start_states(size))
        np.testing.assert_array_equal(R.optimal_steps(lay), gw.optimal_steps(size))
        nxt, goal, hit = R.transition_table(lay)
        ref_nxt, ref_goal = gw.transition_table(size)
        np.testing.assert_array_equal(goal, ref_goal)
        np.testing.assert_array_equal(nxt, ref_nxt)
        assert not hit.any()
        # forward into the outer wall: 4 sides of size - 2 cells, less the goal corner's two
        assert R.transition_table(lay, walls_collide=True)[2].sum() == 4 * (size - 2) - 2


@pytest.mark.parametrize("room", ["dynamic-8x8", "dynamic-16x16"])
def test_dynamic_steps_like_minigrid(room):
    """Same seed and start: the kit's env and plain minigrid give the same observations, rewards, ends."""
    rng = np.random.default_rng(0)
    starts = R.start_states(R.layout(room))
    outcomes = set()
    for seed in range(12):
        start = tuple(int(v) for v in starts[rng.integers(len(starts))])
        kit, ref = R.HSPDynamicObstaclesEnv(room), reference_dynamic(room, start)
        o, _ = kit.reset(seed=seed, options={"start_state": start})
        ro, _ = ref.reset(seed=seed)
        np.testing.assert_array_equal(o, stripped(ro))
        np.testing.assert_array_equal(o, R.encode(kit.layout, kit.state, kit.balls))
        for a in rng.choice(3, 60, p=[0.2, 0.2, 0.6]):
            o, r, term, trunc, _ = kit.step(int(a))
            ro, rr, rterm, rtrunc, _ = ref.step(int(a))
            np.testing.assert_array_equal(o, stripped(ro))
            assert (r, term, trunc) == (rr, rterm, rtrunc)
            if term or trunc:
                outcomes.add("collision" if r < 0 else "goal" if r > 0 else "timeout")
                break
    assert "collision" in outcomes  # the -1 ending is exercised


def test_dynamic_random_start_is_minigrids():
    for seed in range(5):
        kit = R.HSPDynamicObstaclesEnv("dynamic-8x8")
        ref = FullyObsWrapper(R.minigrid_env("dynamic-8x8"))
        ref.unwrapped.agent_start_pos = None  # the registered 8x8 room starts at (1, 1); random starts need None
        o, _ = kit.reset(seed=seed)
        ro, _ = ref.reset(seed=seed)
        np.testing.assert_array_equal(o, stripped(ro))


@pytest.mark.parametrize("room", ["crossing-s9n1", "crossing-s11n5"])
def test_crossing_steps_like_minigrid(room):
    spec, rng = R.get_room(room), np.random.default_rng(1)
    for seed in range(8):
        kit = R.HSPCrossingEnv(room)
        o, _ = kit.reset(seed=seed)
        ref = FullyObsWrapper(CrossingEnv(size=spec.size, num_crossings=spec.num_crossings, obstacle_type="wall",
                                          max_steps=50))
        ref.reset(seed=seed)
        np.testing.assert_array_equal(R.layout(room, seed).walls, kit.layout.walls)
        u = ref.unwrapped  # the agent set on the unwrapped env, where minigrid reads it
        u.agent_pos, u.agent_dir = np.array(kit.state[:2]), kit.state[2]
        np.testing.assert_array_equal(o, stripped(ref.observation(u.gen_obs())))
        np.testing.assert_array_equal(o, R.encode(kit.layout, kit.state))
        for a in rng.integers(0, 3, 50):
            o, r, term, trunc, _ = kit.step(int(a))
            ro, rr, rterm, rtrunc, _ = ref.step(int(a))
            np.testing.assert_array_equal(o, stripped(ro))
            assert (r, term, trunc) == (rr, rterm, rtrunc)
            if term or trunc:
                break


def test_seeded_layouts_reproduce():
    a, b = R.layout("crossing-s11n5", 7), R.layout("crossing-s11n5", 7)
    assert a.fingerprint == b.fingerprint
    assert len({R.layout("crossing-s11n5", s).fingerprint for s in range(20)}) > 15
    e1, e2 = R.HSPCrossingEnv("crossing-s11n5"), R.HSPCrossingEnv("crossing-s11n5")
    np.testing.assert_array_equal(e1.reset(seed=4)[0], e2.reset(seed=4)[0])
    d1, d2 = R.HSPDynamicObstaclesEnv("dynamic-16x16"), R.HSPDynamicObstaclesEnv("dynamic-16x16")
    o1, o2 = d1.reset(seed=9)[0], d2.reset(seed=9)[0]
    np.testing.assert_array_equal(o1, o2)
    for a in (2, 1, 2, 0, 2):
        np.testing.assert_array_equal(d1.step(a)[0], d2.step(a)[0])


def test_crossing_start_states_are_reachable_cells():
    for seed in range(30):
        lay = R.layout("crossing-s11n5", seed)
        dist = R.cell_distance(lay)
        s = R.start_states(lay)
        assert len(s) % 4 == 0 and not lay.walls[s[:, 0], s[:, 1]].any()
        assert (dist[s[:, 0], s[:, 1]] > 0).all()
        free = (~lay.walls) & (dist != 0)
        assert len(s) // 4 <= free.sum()  # cut-off free cells are left out
        opt = R.optimal_steps(lay)
        assert (opt >= dist[s[:, 0], s[:, 1]]).all()  # at least one action per cell


def _brute_force(env, start, seed):
    q, seen = deque([(tuple(start), 0)]), {tuple(start)}
    while q:
        st, k = q.popleft()
        for a in range(3):
            env.reset(seed=seed, options={"start_state": st})
            _, _, term, _, _ = env.step(a)
            if term:
                return k + 1
            if env.state not in seen:
                seen.add(env.state)
                q.append((env.state, k + 1))
    raise AssertionError("goal unreachable")


def test_bfs_optimum_against_the_real_env():
    env, rng = R.HSPCrossingEnv("crossing-s9n1"), np.random.default_rng(2)
    for seed in (0, 5):
        lay = R.layout("crossing-s9n1", seed)
        s, opt = R.start_states(lay), R.optimal_steps(lay)
        for i in rng.choice(len(s), 2, replace=False):
            assert _brute_force(env, s[i], seed) == opt[i]
        best = R.optimal_actions(lay)
        assert best.any(1).all()


@pytest.mark.parametrize("start,match", [
    ((0, 3, 0), "outer wall"), ((7, 7, 0), "is the goal"), ((2, 2, 5), "direction 5"), ("ab", "not a triple"),
])
def test_bad_starts(start, match):
    with pytest.raises(ValueError, match=match):
        R.check_start(R.layout("crossing-s9n1", 3), start)


def test_bad_starts_on_a_layout():
    lay = R.layout("crossing-s9n1", 3)  # a vertical wall at x = 6 with its opening at y = 6
    with pytest.raises(ValueError, match=r"\(6, 2\) is a wall in the crossing-s9n1 layout of seed 3"):
        R.check_start(lay, (6, 2, 0))
    with pytest.raises(ValueError, match="is a wall"):
        R.HSPCrossingEnv("crossing-s9n1").reset(seed=3, options={"start_state": (6, 2, 0)})
    with pytest.raises(ValueError, match="unknown reset option"):
        R.HSPCrossingEnv("crossing-s9n1").reset(seed=3, options={"start": (1, 1, 0)})
    with pytest.raises(ValueError, match="unknown room 'lava'"):
        R.get_room("lava")
    with pytest.raises(ValueError, match="not a dynamic-obstacle room"):
        R.HSPDynamicObstaclesEnv("crossing-s9n1")
    with pytest.raises(ValueError, match="max_steps 0"):
        R.HSPCrossingEnv("crossing-s9n1", max_steps=0)
    with pytest.raises(ValueError, match="action"):
        env = R.HSPDynamicObstaclesEnv("dynamic-8x8")
        env.reset(seed=0)
        env.step(3)
    # a cell the goal cannot reach (found, not typed: the S11N5 layouts wall some off)
    for seed in range(50):
        lay = R.layout("crossing-s11n5", seed)
        cut = np.argwhere((~lay.walls) & (R.cell_distance(lay) < 0))
        if len(cut):
            with pytest.raises(ValueError, match="cannot reach the goal"):
                R.check_start(lay, (*cut[0], 0))
            break
    else:
        pytest.fail("no S11N5 layout in 50 seeds walls a cell off")


def test_held_out_layouts_are_never_training_layouts():
    held = R.eval_layouts("crossing-s9n1")
    assert len(held) == 8 and len({lay.fingerprint for lay in held}) == 8
    assert all(lay.seed >= R.EVAL_SEED_BASE for lay in held)
    train, rng = R.TrainingLayouts("crossing-s9n1"), np.random.default_rng(0)
    seen = set()
    for _ in range(150):
        seed, lay = train.draw(rng)
        assert seed < R.EVAL_SEED_BASE and lay.fingerprint not in train.held_out
        seen.add(lay.fingerprint)
    assert len(seen) > 25  # most of the 34 training layouts of S9N1 turn up
    assert R.eval_obstacle_seeds(3) == [R.EVAL_SEED_BASE + i for i in range(3)]
    with pytest.raises(ValueError, match="held-out layouts are for crossing rooms"):
        R.eval_layouts("dynamic-8x8")


def test_make_trainer_checks_the_room():
    for room in R.OBSTACLE_ROOMS:
        with pytest.raises(ValueError, match=f"room '{room}': the room trainer trains one run"):
            room_training.make_trainer(room, [], [])
        with pytest.raises(ValueError, match=f"room '{room}': needs a RoomConfig with room='{room}'"):
            room_training.make_trainer(room, [SimpleNamespace(size=8)], ["/nonexistent"])
    with pytest.raises(ValueError, match="'size' = 8 does not fit room 'empty-16x16'"):
        room_training.make_trainer("empty-16x16", [SimpleNamespace(size=8)], ["/nonexistent"])  # checked before torch loads
