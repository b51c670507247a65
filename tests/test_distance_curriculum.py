"""HSP by path distance: levels per layout, how they relate to the paper's squares, the samplers."""
import numpy as np
import pytest

from hsp_lib.rl import distance_curriculum as dc
from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import rooms as R
from hsp_lib.rl import samplers
from hsp_lib.rl.curriculum import PAPER_SCHEDULES, GatedSampler, Level, ScheduleSampler


def as_set(a):
    return {tuple(int(v) for v in r) for r in a}


def test_squares_versus_distance_levels_on_empty_16x16():
    """The measured relation: the squares are Chebyshev balls around the goal, the distance levels
    Manhattan balls (the empty room's path distance) covering the same fraction of the room."""
    rows = dc.compare_with_squares(16)
    assert [r["side"] for r in rows] == [3, 5, 7, 9, 11, 13, 14]
    assert [r["square_cells"] for r in rows] == [8, 24, 48, 80, 120, 168, 195]  # Table 7's states / 4
    assert [r["threshold"] for r in rows] == [3, 6, 9, 12, 15, 20, 26]
    assert [r["distance_cells"] for r in rows] == [9, 27, 54, 90, 129, 174, 195]
    for r in rows:
        assert r["distance_cells"] >= r["square_cells"]  # the fraction is reached, whole shells at a time
    assert [r["jaccard"] for r in rows] == [0.7, 0.7, 0.7, 0.7, 0.729, 0.859, 1.0]
    # the "same radius" reading (path distance <= side - 1) is a diamond inside the square: worse, never the room
    assert all(r["diamond_jaccard"] < r["jaccard"] for r in rows)
    assert rows[-1]["diamond_cells"] < 195
    # every square's cell within Chebyshev distance c lies within Manhattan 2c: the distance level of
    # threshold 2 (side - 1) would hold the square; the fraction rule stops well before that
    assert all(r["threshold"] < 2 * (r["side"] - 1) for r in rows[:-1])


def test_distance_levels_of_the_empty_room_are_manhattan():
    lay = R.empty_layout("empty-16x16")
    d = R.cell_distance(lay)
    s = gw.start_states(16)
    np.testing.assert_array_equal(d[s[:, 0], s[:, 1]], (14 - s[:, 0]) + (14 - s[:, 1]))
    lv = dc.DistanceLevels.of(lay)
    assert [len(r) for r in lv.regions] == [36, 108, 216, 360, 516, 696, 780]
    assert sum(len(r) for r in lv.rings) == 780
    levels = lv.level_of()
    assert levels.min() == 0 and levels.max() == 6
    for k, ring in enumerate(lv.rings):
        assert (levels[gw.state_index(16, ring)] == k).all()


def test_distance_levels_follow_the_walls():
    # a layout with a cell in the paper's first square (Chebyshev <= 2 from the goal) behind a wall
    for seed in range(60):
        lay = R.layout("crossing-s9n1", seed)
        lv = dc.DistanceLevels.of(lay)
        d = R.cell_distance(lay)
        behind = [(x, y) for x in range(5, 8) for y in range(5, 8) if d[x, y] > lv.thresholds[0]]
        if behind:
            break
    else:
        pytest.fail("no S9N1 layout in 60 seeds puts a wall between the goal and its 3x3 square")
    assert len(lv.thresholds) == 3 and lv.thresholds[-1] == d.max()
    first = as_set(lv.regions[0])
    assert not any((x, y, h) in first for x, y in behind for h in range(4))  # left to a later level
    assert all(d[x, y] <= lv.thresholds[0] for x, y, _ in first)
    assert as_set(lv.regions[-1]) == as_set(R.start_states(lay))
    # levels are per layout: another layout gives other cells
    other = dc.DistanceLevels.of(R.layout("crossing-s9n1", seed + 1))
    assert as_set(other.regions[0]) != first or other.layout.fingerprint == lay.fingerprint


def test_square_levels_reproduce_the_papers_sampler():
    """The empty room's squares are one case of the level machinery: the same draws as ScheduleSampler."""
    sides = [lv.side for lv in PAPER_SCHEDULES[16]]
    ours = dc.DistanceScheduleSampler("empty-16x16", levels=dc.SquareLevels(sides))
    ref = ScheduleSampler(16)
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    for ep in [*range(1, 40), *range(495, 520), *range(4995, 5010)]:
        a, b = ours.start(ep, r1), ref.start(ep, r2)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]
    with pytest.raises(ValueError, match="square levels assume the empty room"):
        dc.DistanceScheduleSampler("crossing-s9n1", levels=dc.SquareLevels([3, 5, 7])).start(1, r1)


def test_distance_schedule_sampler_alternates_and_follows_the_layout():
    smp, rng = dc.DistanceScheduleSampler("crossing-s9n1"), np.random.default_rng(0)
    assert [lv.start_episode for lv in smp.schedule] == [1, 501, 1001]
    opened, layouts = [], [R.layout("crossing-s9n1", seed) for seed in range(5)]
    for ep in range(1, 1100):
        lay = layouts[ep % 5]
        s, level, op = smp.start(ep, rng, lay)
        regions, rings = smp.pools(lay)
        if op:
            opened.append(ep)
        assert tuple(s) in as_set(regions[level])
        if level == 1:
            assert tuple(s) in as_set(rings[1] if (ep - 501) % 2 == 0 else regions[0])
    assert opened == [501, 1001]
    with pytest.raises(ValueError, match="layout of room 'crossing-s11n5' given to a sampler of room 'crossing-s9n1'"):
        smp.start(1, rng, R.layout("crossing-s11n5", 0))


def test_distance_gated_sampler():
    smp, rng = dc.DistanceGatedSampler("dynamic-8x8", threshold=0.8, window=10), np.random.default_rng(0)
    levels = []
    for ep in range(1, 60):
        levels.append(smp.start(ep, rng)[1])
        smp.record(ep % 10 != 0 or ep > 20)
    assert levels[:10] == [0] * 10 and levels[10] == 1 and levels[20] == 2 and max(levels) == 2
    # on the empty room it opens exactly where the square-region gate opens for the same successes
    ref = GatedSampler(8, threshold=0.8, window=10)
    r2 = np.random.default_rng(0)
    ref_levels = []
    for ep in range(1, 60):
        ref_levels.append(ref.start(ep, r2)[1])
        ref.record(ep % 10 != 0 or ep > 20)
    assert levels == ref_levels
    smp2 = dc.DistanceGatedSampler("dynamic-8x8", threshold=0.8, window=10)
    smp2.load_state_dict(smp.state_dict())
    assert smp2.state_dict() == smp.state_dict()


def test_uniform_room_sampler_and_factory():
    smp, rng = samplers.make_room_sampler("crossing-s9n1", "dqn"), np.random.default_rng(1)
    lay = R.layout("crossing-s9n1", 2)
    seen = {tuple(int(v) for v in smp.start(e, rng, lay)[0]) for e in range(1, 2000)}
    assert seen == as_set(R.start_states(lay))
    assert isinstance(samplers.make_room_sampler("dynamic-16x16", "hsp-dqn"), dc.DistanceScheduleSampler)
    assert isinstance(samplers.make_room_sampler("dynamic-16x16", "hsp-gated"), dc.DistanceGatedSampler)
    assert type(samplers.make_room_sampler("dynamic-16x16", "reverse")).__name__ == "ReverseCurriculumSampler"
    with pytest.raises(ValueError, match="unknown algorithm 'ppo'"):
        samplers.make_room_sampler("dynamic-16x16", "ppo")
    with pytest.raises(ValueError, match="reverse curriculum's, not 'dqn'"):
        samplers.make_room_sampler("dynamic-16x16", "dqn", r_min=0.2)


@pytest.mark.parametrize("kwargs,match", [
    ({"fractions": [0.5, 0.2, 1.0]}, "must increase"),
    ({"fractions": [0.1, 0.5]}, "end at 1"),
    ({"fractions": [0.1, 1.0]}, "2 level fractions for a schedule of 3"),
    ({"schedule": (Level(2, 3),)}, "must start at episode 1"),
])
def test_bad_distance_schedules(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dc.DistanceScheduleSampler("dynamic-8x8", **kwargs)


def test_bad_gate_and_thresholds():
    with pytest.raises(ValueError, match="gate threshold 1.5"):
        dc.DistanceGatedSampler("dynamic-8x8", threshold=1.5)
    with pytest.raises(ValueError, match="gate threshold 'high'"):
        dc.DistanceGatedSampler("dynamic-8x8", threshold="high")
    with pytest.raises(ValueError, match="not both"):
        dc.DistanceScheduleSampler("empty-8x8", fractions=[0.2, 0.5, 1.0], levels=dc.SquareLevels([3, 5, 6]))
    with pytest.raises(ValueError, match="gate window 0"):
        dc.DistanceGatedSampler("dynamic-8x8", window=0)
    with pytest.raises(ValueError, match="non-decreasing"):
        dc.DistanceLevels.of(R.empty_layout("empty-8x8"), thresholds=[3, 2])
