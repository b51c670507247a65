"""Start-state samplers: the HSP schedule as data, alternation, and the success gate."""
import numpy as np
import pytest

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.curriculum import PAPER_SCHEDULES, GatedSampler, Level, ScheduleSampler, UniformSampler, level_table


def as_set(a):
    return {tuple(int(v) for v in r) for r in a}


def test_table7_schedule():
    rows = level_table(16)
    assert [r["episodes"] for r in rows] == ["1-500", "501-1000", "1001-2000", "2001-3000", "3001-4000", "4001-5000", "5001-8000"]
    assert [r["area"] for r in rows] == ["3x3", "5x5", "7x7", "9x9", "11x11", "13x13", "14x14"]
    assert [r["start_states"] for r in rows] == [32, 96, 192, 320, 480, 672, 780]
    assert [lv.start_episode for lv in PAPER_SCHEDULES[8]] == [1, 501, 1001]
    assert level_table(8)[-1]["start_states"] == 140


def test_schedule_sampler_levels_and_alternation():
    smp = ScheduleSampler(16)
    rng = np.random.default_rng(0)
    r3, r5 = as_set(gw.region_start_states(16, 3)), as_set(gw.region_start_states(16, 5))
    ring = r5 - r3
    opened_at = []
    seen_new, seen_old = set(), set()
    for ep in range(1, 1001):
        s, level, opened = smp.start(ep, rng)
        if opened:
            opened_at.append(ep)
        s = tuple(int(v) for v in s)
        if ep <= 500:
            assert level == 0 and s in r3
        else:
            assert level == 1
            if (ep - 501) % 2 == 0:
                assert s in ring
                seen_new.add(s)
            else:
                assert s in r3
                seen_old.add(s)
    assert opened_at == [501]
    assert seen_new <= ring and len(seen_new) > 0.9 * len(ring)  # 250 draws from 64 ring states
    assert seen_old == r3
    assert smp.level_at(5001) == 6 and smp.level_at(8000) == 6


def test_uniform_sampler_covers_everything():
    smp, rng = UniformSampler(8), np.random.default_rng(1)
    seen = {tuple(int(v) for v in smp.start(e, rng)[0]) for e in range(1, 3000)}
    assert seen == as_set(gw.start_states(8))


def test_gated_sampler_opens_on_success():
    smp, rng = GatedSampler(8, threshold=0.8, window=10), np.random.default_rng(0)
    levels = []
    for ep in range(1, 60):
        _, level, _ = smp.start(ep, rng)
        levels.append(level)
        smp.record(ep % 10 != 0 or ep > 20)  # 90% success: the gate opens after each full window
    assert levels[:10] == [0] * 10 and levels[10] == 1 and levels[20] == 2 and max(levels) == 2
    # failing keeps it on the level
    smp2 = GatedSampler(8, threshold=0.8, window=10)
    for ep in range(1, 100):
        smp2.start(ep, rng)
        smp2.record(False)
    assert smp2.start(100, rng)[1] == 0
    # state round trip
    smp3 = GatedSampler(8, threshold=0.8, window=10)
    smp3.load_state_dict(smp.state_dict())
    assert smp3.state_dict() == smp.state_dict()


def test_bad_schedules():
    with pytest.raises(ValueError, match="must start at episode 1"):
        ScheduleSampler(16, (Level(5, 3), Level(10, 5)))
    with pytest.raises(ValueError, match="increasing"):
        ScheduleSampler(16, (Level(1, 5), Level(10, 3)))
