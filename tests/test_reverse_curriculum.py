"""The reverse curriculum (Florensa et al. 2017): growth from the goal, the [R_min, R_max] filter, checkpoints."""
import numpy as np
import pytest

from hsp_lib.rl import rooms as R
from hsp_lib.rl.reverse_curriculum import ReverseCurriculumSampler, brownian_starts


def run(smp, episodes, success_of, rng, first=1, layout=None):
    """Drive the sampler with a success model ``success_of(state, rng)``; the states it drew."""
    drawn = []
    for ep in range(first, first + episodes):
        s, _, opened = smp.start(ep, rng, layout)
        assert not opened
        drawn.append(tuple(int(v) for v in s))
        smp.record(success_of(drawn[-1], rng))
    return drawn


def test_defaults_are_the_papers_bounds():
    smp = ReverseCurriculumSampler("dynamic-16x16")
    assert (smp.r_min, smp.r_max) == (0.1, 0.9)


def test_first_candidates_are_near_the_goal():
    lay = R.empty_layout("dynamic-16x16")
    walked = brownian_starts(lay, [(14, 14, d) for d in range(4)], horizon=4, n_samples=100, rng=np.random.default_rng(0))
    d = R.cell_distance(lay)
    assert len(walked) == 100 and all(0 < d[x, y] <= 4 for x, y, _ in walked)
    smp, rng = ReverseCurriculumSampler("dynamic-16x16", brownian_horizon=4), np.random.default_rng(0)
    smp.start(1, rng)
    assert smp.iteration == 0 and all(0 < d[x, y] <= 4 for x, y, _ in smp.candidates)


def test_keeps_the_starts_of_intermediate_difficulty():
    """A policy that always succeeds within 2 cells, half the time at 3-5, never beyond: the good starts are
    the 3-5 band, never the too easy or too hard ones."""
    d = R.cell_distance(R.empty_layout("dynamic-16x16"))

    def success(s, rng):
        k = d[s[0], s[1]]
        return bool(k <= 2 or (k <= 5 and rng.random() < 0.5))

    smp = ReverseCurriculumSampler("dynamic-16x16", n_new=20, n_old=10, brownian_horizon=6, iteration_episodes=200,
                                   min_tries=4)
    rng = np.random.default_rng(1)
    run(smp, 200 * 6 + 1, success, rng)
    good = [d[x, y] for x, y, _ in smp.good_starts]
    assert good and all(3 <= k <= 5 for k in good)
    assert all(3 <= d[x, y] <= 5 for x, y, _ in smp.state_dict()["old"])


def test_grows_past_starts_that_are_too_easy():
    """Always succeeding: nothing is in [R_min, R_max], so the expansion grows from the easy starts outwards."""
    d = R.cell_distance(R.empty_layout("dynamic-16x16"))
    smp, rng = ReverseCurriculumSampler("dynamic-16x16", brownian_horizon=5, iteration_episodes=60), np.random.default_rng(2)
    far = []
    for it in range(8):
        drawn = run(smp, 60, lambda s, r: True, rng, first=1 + 60 * it)
        far.append(max(d[x, y] for x, y, _ in drawn))
    assert far[-1] > far[0] + 5


def test_checkpoint_resumes_identically():
    d = R.cell_distance(R.empty_layout("dynamic-8x8"))

    def success(s, rng):
        return bool(rng.random() < 1.0 / d[s[0], s[1]])

    kw = dict(iteration_episodes=50, brownian_horizon=4)
    a, ra = ReverseCurriculumSampler("dynamic-8x8", **kw), np.random.default_rng(3)
    whole = run(a, 300, success, ra)
    b, rb = ReverseCurriculumSampler("dynamic-8x8", **kw), np.random.default_rng(3)
    first = run(b, 130, success, rb)
    state, rng_state = b.state_dict(), rb.bit_generator.state
    c, rc = ReverseCurriculumSampler("dynamic-8x8", **kw), np.random.default_rng(0)
    c.load_state_dict(state)
    rc.bit_generator.state = rng_state
    rest = run(c, 170, success, rc, first=131)
    assert first + rest == whole
    assert c.state_dict() == a.state_dict()


def test_crossing_layouts_get_starts_that_fit():
    smp, rng = ReverseCurriculumSampler("crossing-s11n5", iteration_episodes=20), np.random.default_rng(4)
    layouts = [R.layout("crossing-s11n5", s) for s in range(6)]
    for ep in range(1, 121):
        lay = layouts[ep % 6]
        s, _, _ = smp.start(ep, rng, lay)
        R.check_start(lay, s)  # a free cell the goal reaches in this episode's layout
        smp.record(bool(rng.random() < 0.5))


@pytest.mark.parametrize("kwargs,match", [
    ({"r_min": 0.5, "r_max": 0.4}, "'r_min' = 0.5 exceeds 'r_max' = 0.4"),
    ({"r_max": 1.5}, "'r_max' = 1.5 must be a number in"),
    ({"n_new": 0}, "'n_new' = 0 must be a positive integer"),
    ({"n_old": -1}, "'n_old' = -1 must be a non-negative integer"),
    ({"brownian_horizon": 2.5}, "'brownian_horizon'"),
    ({"iteration_episodes": True}, "'iteration_episodes'"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ReverseCurriculumSampler("dynamic-8x8", **kwargs)


def test_bad_use_and_state():
    smp = ReverseCurriculumSampler("dynamic-8x8")
    with pytest.raises(ValueError, match="record\\(\\) before start"):
        smp.record(True)
    with pytest.raises(ValueError, match="lacks field"):
        smp.load_state_dict({"good": []})
    bad = smp.state_dict() | {"good": [[1, 2]]}
    with pytest.raises(ValueError, match="field 'good'.*not a triple"):
        smp.load_state_dict(bad)
