"""hsp_lib.kit.stats against hand-computed cases, coverage on a seeded sample, determinism, bad input."""
import numpy as np
import pandas as pd
import pytest

from hsp_lib.kit import stats as st


def test_iqm_trims_a_quarter_each_side():
    assert st.iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx(np.mean([3, 4, 5, 6]))  # k = 2
    assert st.iqm([1, 2, 9]) == pytest.approx(4.0)  # n < 4: the mean
    assert st.iqm([10, 0, 5, 1, 7]) == pytest.approx(np.mean([1, 5, 7]))  # k = 1, unsorted input
    np.testing.assert_allclose(st.iqm(np.array([[1, 2, 3, 40], [0, 0, 1, 1]]), axis=1), [2.5, 0.5])


def test_bootstrap_of_a_constant_is_a_point():
    iv = st.bootstrap_interval([0.1] * 7, n_boot=500)
    assert iv.estimate == iv.lo == iv.hi == pytest.approx(0.1) and iv.n == 7
    one = st.bootstrap_interval([42], n_boot=100)
    assert (one.estimate, one.lo, one.hi) == (42.0, 42.0, 42.0)


def test_bootstrap_interval_brackets_and_is_deterministic():
    v = [24.5, 92.95, 88.0, 60.0, 71.3]
    a, b = st.bootstrap_interval(v, seed=3), st.bootstrap_interval(v, seed=3)
    assert a == b
    assert a.estimate == pytest.approx(np.mean(v)) and min(v) <= a.lo < a.estimate < a.hi <= max(v)
    # another generator, other resamples (with 10000 resamples of 5 seeds both land on the same atoms)
    assert st.bootstrap_interval(v, seed=4, n_boot=300) != st.bootstrap_interval(v, seed=3, n_boot=300)
    med = st.bootstrap_interval(v, "median", n_boot=2000)
    assert med.estimate == pytest.approx(71.3)
    assert st.bootstrap_interval(v, level=0.5).hi - st.bootstrap_interval(v, level=0.5).lo < a.hi - a.lo


def test_bootstrap_coverage_is_roughly_nominal():
    """200 seeded normal samples of 30: the percentile interval of the mean should cover 0 about 95%
    of the time (the percentile bootstrap runs a little short at n = 30: accept 88-99%)."""
    rng = np.random.default_rng(123)
    covered = [
        (iv := st.bootstrap_interval(rng.normal(0.0, 1.0, 30), n_boot=1000, seed=i)).lo <= 0.0 <= iv.hi
        for i in range(200)
    ]
    assert 0.88 <= np.mean(covered) <= 0.99


def test_probability_of_improvement_by_hand():
    # pairs (x, y): 3>1, 3>2, 3=3 (1/2), 1<2... x=[3, 1], y=[1, 2, 3]
    # x=3: 1 + 1 + 0.5 ; x=1: 0 (1=1 -> 0.5) + 0 + 0  -> (2.5 + 0.5) / 6 = 0.5
    assert st.probability_of_improvement([3, 1], [1, 2, 3], n_boot=200).estimate == pytest.approx(0.5)
    assert st.probability_of_improvement([5, 6], [1, 2], n_boot=200).estimate == 1.0
    assert st.probability_of_improvement([1, 2], [5, 6], n_boot=200).estimate == 0.0
    assert st.probability_of_improvement([4, 4], [4], n_boot=200).estimate == 0.5
    iv = st.probability_of_improvement([5, 6], [1, 2], n_boot=200)
    assert iv.lo == iv.hi == 1.0  # every resample keeps x above y
    iv = st.probability_of_improvement([1.0, 2.0, 5.0, 7.0], [0.0, 3.0, 4.0, 6.0], n_boot=2000)
    assert iv.estimate == pytest.approx(9 / 16) and 0.0 <= iv.lo < 9 / 16 < iv.hi <= 1.0
    # strata: the mean over strata of each stratum's P(X > Y)
    strat = st.probability_of_improvement({"8": [5, 6], "16": [1, 2]}, {"8": [1, 2], "16": [3, 1]}, n_boot=200)
    assert strat.estimate == pytest.approx((1.0 + 0.375) / 2)


def test_difference_and_stratified_aggregates():
    d = st.difference([90, 92, 94], [50, 60, 70], n_boot=2000)
    assert d.estimate == pytest.approx(32.0) and d.lo < 32 < d.hi and d.n == 6
    assert st.difference([3, 3], [1, 1], n_boot=100).lo == 2.0
    # stratified mean: every stratum weighs the same, whatever its seed count
    s = st.stratified_bootstrap({"a": [0.0, 0.0, 0.0, 0.0], "b": [10.0]}, n_boot=300)
    assert s.estimate == 5.0 and s.lo == s.hi == 5.0 and s.n == 5
    s = st.stratified_bootstrap({"a": [1.0, 2.0, 3.0], "b": [10.0, 20.0, 30.0]}, n_boot=2000)
    assert s.estimate == pytest.approx(11.0) and s.lo < 11 < s.hi
    pooled = st.stratified_bootstrap({"a": [1, 2, 3, 4], "b": [5, 6, 7, 8]}, "iqm", n_boot=100)
    assert pooled.estimate == pytest.approx(4.5)  # IQM of 1..8 = mean(3..6)
    sd = st.difference({"a": [5.0, 7.0], "b": [1.0]}, {"a": [1.0, 3.0], "b": [1.0]}, n_boot=500)
    assert sd.estimate == pytest.approx(2.0)  # ((6 - 2) + (1 - 1)) / 2
    # a stratum's resample never borrows seeds from another: stratum b stays 0 in every resample
    custom = st.stratified_bootstrap({"a": [1.0, 2.0], "b": [0.0, 0.0]}, lambda s: s[1].max(axis=-1), n_boot=200)
    assert custom.lo == custom.hi == 0.0


def test_determinism_across_functions():
    x, y = [0.7, 0.9, 0.95, 0.2], [0.5, 0.99, 0.6]
    for f in (st.difference, st.probability_of_improvement):
        assert f(x, y, seed=11, n_boot=500) == f(x, y, seed=11, n_boot=500)
    assert st.summarize(x, seed=2) == st.summarize(x, seed=2)


def test_summaries_keep_integers():
    s = st.summarize(np.array([774, 191, 769]), n_boot=500)
    assert s.n == 3 and isinstance(s.min, int) and isinstance(s.max, int) and s.values == (774, 191, 769)
    assert all(type(v) is int for v in s.values)
    assert s.median == 769.0 and s.mean.estimate == pytest.approx(578.0)
    assert st.summarize([1.5]).std == 0.0
    df = pd.DataFrame({"size": [8, 8, 16, 16, 16], "algorithm": ["dqn"] * 5, "seed": [0, 1, 0, 1, 2],
                       "succeeded": [140, 138, 774, 191, 769]})
    t = st.summarize_cells(df, "succeeded", ["size", "algorithm"], n_boot=500)
    assert t["size"].tolist() == [8, 16] and t["n"].tolist() == [2, 3] and t["n"].dtype.kind == "i"
    assert t["min"].tolist() == [138, 191] and t["values"].iloc[1] == (774, 191, 769)
    assert t["mean"].tolist() == pytest.approx([139.0, 578.0]) and (t.ci_lo <= t["mean"]).all()
    g = st.groups(df, "succeeded", "size")
    assert list(g) == [8, 16] and g[16].tolist() == [774, 191, 769]


def test_curve_distance_by_hand():
    ref = pd.Series([77.4, 99.8, 100.0, 100.0], index=["1-500", "501-1000", "1001-2000", "2001-3000"])
    curves = pd.DataFrame([[67.4, 99.8, 100.0, 100.0],   # |d| = 10, 0, 0, 0 -> 2.5
                           [87.4, 89.8, 90.0, 100.0]],   # 10, 10, 10, 0 -> 7.5
                          columns=ref.index)
    d = st.curve_distance(curves[curves.columns[::-1]], ref, n_boot=1000)  # columns aligned by label
    assert d.per_seed["all"] == pytest.approx((2.5, 7.5)) and d.distance.estimate == pytest.approx(5.0)
    assert 2.5 <= d.distance.lo < 5.0 < d.distance.hi <= 7.5
    assert d.per_block["all"]["501-1000"] == pytest.approx(-5.0)
    arr = st.curve_distance(curves.to_numpy(), ref.to_numpy(), n_boot=100)
    assert arr.per_seed["all"] == d.per_seed["all"]
    both = st.curve_distance({"dqn": curves, "hsp": curves.iloc[:1]}, {"dqn": ref, "hsp": ref}, n_boot=500)
    assert both.distance.estimate == pytest.approx((5.0 + 2.5) / 2) and both.distance.n == 3


def test_seed_to_seed_distance_by_hand():
    a = np.array([[0.0, 10.0], [10.0, 10.0], [0.0, 30.0]])  # pairs: (0,1) 5, (0,2) 10, (1,2) 15 -> mean 10
    assert st.seed_to_seed_distance(a) == pytest.approx(10.0)
    assert st.seed_to_seed_distance(pd.DataFrame(a, columns=["1-500", "501-1000"])) == pytest.approx(10.0)
    same = np.tile([50.0, 60.0], (4, 1))
    assert st.seed_to_seed_distance({"dqn": a, "hsp": same}) == pytest.approx(5.0)  # mean over groups
    assert np.isnan(st.seed_to_seed_distance({"dqn": a, "hsp": a[:1]}))  # one seed: no pair
    # A reference drawn from the curves' own distribution lies, on average, at this distance from them.
    rng = np.random.default_rng(1)
    runs = rng.normal(50.0, 8.0, size=(4000, 3))
    far = np.mean([st.curve_distance(runs[10 * i:10 * i + 10], runs[3000 + i], n_boot=1).distance.estimate
                   for i in range(300)])
    floor = st.seed_to_seed_distance(runs[:400])
    assert floor == pytest.approx(2 * 8.0 / np.sqrt(np.pi), rel=0.03)  # E|X - Y| for two N(50, 8) draws
    assert far == pytest.approx(floor, rel=0.05)
    with pytest.raises(ValueError, match="group 'x'.*NaN"):
        st.seed_to_seed_distance({"x": np.array([[1.0, np.nan], [1.0, 2.0]])})
    with pytest.raises(ValueError, match="seeds, blocks"):
        st.seed_to_seed_distance(np.ones(3))


@pytest.mark.parametrize("call, match", [
    (lambda: st.bootstrap_interval([]), "empty group"),
    (lambda: st.bootstrap_interval([1.0, np.nan]), "not finite"),
    (lambda: st.bootstrap_interval([[1.0, 2.0]]), "1-D"),
    (lambda: st.bootstrap_interval(["a", "b"]), "numbers"),
    (lambda: st.bootstrap_interval([1.0], level=95), "level"),
    (lambda: st.bootstrap_interval([1.0], n_boot=0), "n_boot"),
    (lambda: st.bootstrap_interval([1.0], "mode"), "unknown statistic"),
    (lambda: st.difference([1.0], []), "y: empty"),
    (lambda: st.difference({"a": [1.0]}, [1.0]), "both"),
    (lambda: st.difference({"a": [1.0], "b": [2.0]}, {"a": [1.0], "c": [2.0]}), "mismatched strata.*'b'.*'c'"),
    (lambda: st.probability_of_improvement({"a": [1.0]}, {"b": [1.0]}), "mismatched strata"),
    (lambda: st.stratified_bootstrap({}), "no strata"),
    (lambda: st.stratified_bootstrap({"a": [1.0], "b": [np.inf]}), r"strata\['b'\].*not finite"),
    (lambda: st.stratified_bootstrap({"a": [1.0]}, "max"), "unknown aggregate"),
    (lambda: st.curve_distance(pd.DataFrame({"1-500": [1.0]}), pd.Series([1.0, 2.0], index=["1-500", "501-1000"])),
     r"reference only \['501-1000'\]"),
    (lambda: st.curve_distance({"dqn": np.ones((2, 3))}, {"hsp": np.ones(3)}), "mismatched strata"),
    (lambda: st.curve_distance(np.ones((2, 3)), np.ones(4)), "seeds, blocks"),
    (lambda: st.curve_distance(np.array([[1.0, np.nan]]), np.ones(2)), "NaN"),
    (lambda: st.groups(pd.DataFrame({"seed": [0, 0], "c": [1, 1], "v": [1.0, 2.0]}), "v", "c"), "seed 0 appears twice"),
    (lambda: st.groups(pd.DataFrame({"seed": [0], "v": [1.0]}), "v", "cell"), r"no column\(s\) \['cell'\]"),
])
def test_bad_input_is_one_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_mean_ci_str_is_the_kits_one_bootstrap():
    from hsp_lib.rl import evaluation as ev

    values = [1.1, 2.0, 3.0, 4.3]
    ci = st.bootstrap_interval(values)
    assert st.mean_ci_str(values) == f"{ci.estimate:.2f} [{ci.lo:.2f}, {ci.hi:.2f}]" and ci.lo < 2.6 < ci.hi
    assert st.mean_ci_str([3, 5]).startswith("4 [") and st.mean_ci_str([7]) == "7"
    assert ev.mean_ci_str is st.mean_ci_str  # notebooks 02-03 and 08 print intervals from one function
    with pytest.raises(ValueError, match="empty group"):
        st.mean_ci_str([])


# ----------------------------------------------------------------------------- small-n tests and intervals
def test_permutation_test_by_hand():
    r = st.permutation_test([1, 2, 3], [4, 5, 6])
    assert r.exact and r.n_splits == 20 and r.difference == pytest.approx(-3.0)
    assert r.p_value == pytest.approx(2 / 20)  # only the observed split and its mirror are as extreme
    same = st.permutation_test([1, 2, 3], [1, 2, 3])
    assert same.p_value == pytest.approx(1.0) and same.difference == 0
    # 2 against 2: splits of {0, 0, 1, 1}: |d| = 1 for 2 of 6 splits
    assert st.permutation_test([0, 0], [1, 1]).p_value == pytest.approx(2 / 6)


def test_permutation_test_monte_carlo_says_so_and_is_seeded():
    rng = np.random.default_rng(1)
    x, y = rng.normal(1, 1, 15), rng.normal(0, 1, 15)
    mc = st.permutation_test(x, y, max_exact=1000, n_resamples=20_000)
    assert not mc.exact and "Monte Carlo" in mc.method and 0 < mc.p_value <= 1
    assert st.permutation_test(x, y, max_exact=1000, n_resamples=20_000) == mc
    small = st.permutation_test(x[:6], y[:6])
    mc_small = st.permutation_test(x[:6], y[:6], max_exact=10, n_resamples=20_000)
    assert small.exact and abs(small.p_value - mc_small.p_value) < 0.02


def test_permutation_test_agrees_with_scipy():
    sps = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(2)
    x, y = rng.normal(0.8, 1, 7), rng.normal(0, 1, 7)
    ref = sps.permutation_test((x, y), lambda a, b: np.mean(a) - np.mean(b), permutation_type="independent",
                               alternative="two-sided", n_resamples=np.inf)
    assert st.permutation_test(x, y).p_value == pytest.approx(ref.pvalue, abs=1e-9)


@pytest.mark.parametrize("k, n, lo, hi", [
    (5, 5, 0.025 ** (1 / 5), 1.0),  # 0.478: the failure rate's upper bound is 52.2%
    (0, 5, 0.0, 1 - 0.025 ** (1 / 5)),
    (1, 10, 0.002529, 0.445016),
    (5, 10, 0.187086, 0.812914),
])
def test_clopper_pearson_known_values(k, n, lo, hi):
    ci = st.clopper_pearson(k, n)
    assert ci.estimate == pytest.approx(k / n) and ci.n == n
    assert (ci.lo, ci.hi) == pytest.approx((lo, hi), abs=1e-5)
    assert st.clopper_pearson_bisect(k, n) == pytest.approx((lo, hi), abs=1e-5)
    assert round(st.clopper_pearson(5, 5).lo, 3) == 0.478


def test_clopper_pearson_bisection_agrees_with_scipy():
    sps = pytest.importorskip("scipy.stats")
    for k, n in [(3, 7), (0, 20), (19, 20), (400, 780)]:
        lo = 0.0 if k == 0 else sps.beta.ppf(0.025, k, n - k + 1)
        hi = 1.0 if k == n else sps.beta.ppf(0.975, k + 1, n - k)
        assert st.clopper_pearson_bisect(k, n) == pytest.approx((lo, hi), abs=1e-7)


def test_clopper_pearson_refuses_bad_counts():
    for k, n in [(6, 5), (-1, 5), (0, 0)]:
        with pytest.raises(ValueError):
            st.clopper_pearson(k, n)


def test_quantile_and_nearest():
    v = [10.0, 20.0, 20.0, 40.0]
    assert st.quantile_of(20.0, v) == pytest.approx((1 + 1) / 4)  # one below, two tied count half
    assert st.quantile_of(5.0, v) == 0 and st.quantile_of(50.0, v) == 1
    assert st.nearest_within(33.0, v, 5.0) == (40.0, 7.0, False)
    assert st.nearest_within(23.0, v, 5.0) == (20.0, 3.0, True)
