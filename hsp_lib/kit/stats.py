"""Statistics over seeds: summaries, bootstrap intervals, differences, probability of improvement.

Generic (no grid-world knowledge): the inputs are per-seed values, one value per independently
trained run, either a plain 1-D array (one *cell*, e.g. DQN on 16x16 under one reading) or a mapping
``{stratum: values}`` (several cells aggregated, e.g. both grid sizes, or both algorithms).

Conventions (those of rliable, Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice",
which this module re-implements in the part the kit needs because rliable 1.2 does not import with
pandas 3):

- **Percentile bootstrap.** With ``n`` seeds ``v_1..v_n`` and a statistic ``T``, draw ``B`` resamples
  ``v*_b`` of size ``n`` with replacement, compute ``T(v*_b)`` and report the ``alpha/2`` and
  ``1 - alpha/2`` quantiles of the ``B`` values around the point estimate ``T(v)``; ``level = 1 - alpha``.
- **Stratified bootstrap.** With strata ``k = 1..K`` (tasks, cells) holding ``n_k`` seeds each, a
  resample draws ``n_k`` seeds with replacement *within each stratum* independently, so every
  resample keeps every stratum and its seed count; the aggregate is then computed over the strata.
- Every resampling uses ``numpy.random.default_rng(seed)`` (``seed=0`` by default), so the same call
  returns the same interval.
- Values must be finite; an empty group, a NaN or a stratum present in one group only is an error.
  Counts handed in as integers stay integers where they are reported back (``n``, ``min``, ``max``,
  ``values``).
"""
from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, TypeAlias

import numpy as np
import pandas as pd

# Explicit aliases: pandas has no type information here (pd.Series is Any to mypy), and an implicit
# alias involving Any is not accepted as a type.
ArrayLike: TypeAlias = Sequence[float] | np.ndarray | pd.Series
Strata: TypeAlias = Mapping[Hashable, ArrayLike]
# A statistic maps resampled values, shape (B, n), to one number per resample, shape (B,).
Statistic: TypeAlias = Callable[[np.ndarray], np.ndarray]
# An aggregate maps one (B, n_k) array per stratum to one number per resample, shape (B,).
Aggregate: TypeAlias = Callable[[list[np.ndarray]], np.ndarray]

N_BOOT = 10_000


@dataclass(frozen=True)
class Interval:
    """A point estimate with its percentile bootstrap interval ``[lo, hi]`` at ``level``."""

    estimate: float
    lo: float
    hi: float
    level: float
    n: int  # seeds behind the estimate (summed over strata and groups)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def __str__(self) -> str:
        return f"{self.estimate:.2f} [{self.lo:.2f}, {self.hi:.2f}]"


@dataclass(frozen=True)
class Summary:
    """One cell over its seeds: the values themselves, their spread, and the mean's interval."""

    n: int
    mean: Interval
    median: float
    iqm: float
    std: float  # sample standard deviation (ddof 1; 0.0 for one seed)
    min: float | int
    max: float | int
    values: tuple[float | int, ...]

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        m = d.pop("mean")
        return {"n": d.pop("n"), "mean": m["estimate"], "ci_lo": m["lo"], "ci_hi": m["hi"], **d}


# ----------------------------------------------------------------------------- validation
def check_values(values: ArrayLike, name: str = "values") -> np.ndarray:
    """A non-empty 1-D array of finite numbers (integers kept as integers); ValueError otherwise."""
    if isinstance(values, (str, bytes)) or isinstance(values, Mapping):
        raise ValueError(f"{name}: expected a 1-D sequence of numbers, got {type(values).__name__}")
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D sequence of per-seed values, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name}: empty group (no seeds)")
    if arr.dtype == bool:
        arr = arr.astype(np.int64)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"{name}: values must be numbers, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name}: value {arr[bad]} at position {bad} is not finite (NaN or inf)")
    return arr


def check_strata(strata: Strata, name: str = "strata") -> dict[Hashable, np.ndarray]:
    if not isinstance(strata, Mapping):
        raise ValueError(f"{name}: expected a mapping {{stratum: per-seed values}}, got {type(strata).__name__}")
    if not strata:
        raise ValueError(f"{name}: no strata")
    return {k: check_values(v, f"{name}[{k!r}]") for k, v in strata.items()}


def _matched(x: Strata, y: Strata, names: tuple[str, str]) -> tuple[dict, dict]:
    xs, ys = check_strata(x, names[0]), check_strata(y, names[1])
    if set(xs) != set(ys):
        only_x, only_y = sorted(map(str, set(xs) - set(ys))), sorted(map(str, set(ys) - set(xs)))
        raise ValueError(f"mismatched strata: only in {names[0]}: {only_x}; only in {names[1]}: {only_y}")
    return xs, {k: ys[k] for k in xs}


def _check_boot(n_boot: int, level: float) -> None:
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot={n_boot!r} must be a positive integer")
    if not 0 < level < 1:
        raise ValueError(f"level={level!r} must lie strictly between 0 and 1 (e.g. 0.95)")


# ----------------------------------------------------------------------------- statistics
def iqm(values: np.ndarray, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle half of the sorted values.

    With ``n`` values sorted ``v_(1) <= ... <= v_(n)`` and ``k = floor(n / 4)``,
    ``IQM = mean(v_(k+1), ..., v_(n-k))`` (scipy's ``trim_mean(v, 0.25)``, what rliable uses);
    for ``n < 4`` nothing is trimmed and it is the mean.
    """
    v = np.sort(np.asarray(values, float), axis=axis)
    n = v.shape[axis]
    k = n // 4
    out = np.take(v, np.arange(k, n - k), axis=axis).mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def _iqm_rows(samples: np.ndarray) -> np.ndarray:
    """:func:`iqm` of each row of a (B, n) array, shape (B,) (an array, never a lone float)."""
    return np.asarray(iqm(samples, axis=-1))


STATISTICS: dict[str, Statistic] = {
    "mean": lambda a: a.mean(axis=-1),
    "median": lambda a: np.median(a, axis=-1),
    "iqm": _iqm_rows,
}


def _statistic(statistic: str | Statistic) -> Statistic:
    if callable(statistic):
        return statistic
    if statistic not in STATISTICS:
        raise ValueError(f"unknown statistic {statistic!r}: use one of {sorted(STATISTICS)} or a callable")
    return STATISTICS[statistic]


def aggregate_mean(samples: list[np.ndarray]) -> np.ndarray:
    """Mean over strata of each stratum's mean over seeds: ``(1/K) sum_k mean(v_k)`` (strata weigh equally)."""
    return np.mean([s.mean(axis=-1) for s in samples], axis=0)


def aggregate_iqm(samples: list[np.ndarray]) -> np.ndarray:
    """IQM of all seeds of all strata pooled (rliable's ``aggregate_iqm``; strata weigh by their seed count)."""
    return _iqm_rows(np.concatenate(samples, axis=-1))


AGGREGATES: dict[str, Aggregate] = {"mean": aggregate_mean, "iqm": aggregate_iqm}


def _aggregate(aggregate: str | Aggregate) -> Aggregate:
    if callable(aggregate):
        return aggregate
    if aggregate not in AGGREGATES:
        raise ValueError(f"unknown aggregate {aggregate!r}: use one of {sorted(AGGREGATES)} or a callable")
    return AGGREGATES[aggregate]


def _resample(rng: np.random.Generator, arrays: list[np.ndarray], n_boot: int) -> list[np.ndarray]:
    """One (n_boot, n_k) resample per stratum, seeds drawn with replacement within the stratum."""
    return [a[rng.integers(len(a), size=(n_boot, len(a)))].astype(float) for a in arrays]


def _interval(point: float, boots: np.ndarray, level: float, n: int) -> Interval:
    alpha = 1 - level
    lo, hi = np.quantile(boots, [alpha / 2, 1 - alpha / 2])
    return Interval(float(point), float(lo), float(hi), float(level), int(n))


def bootstrap_interval(values: ArrayLike, statistic: str | Statistic = "mean", n_boot: int = N_BOOT,
                       seed: int = 0, level: float = 0.95) -> Interval:
    """``statistic`` of one cell's per-seed values with its percentile bootstrap interval over seeds.

    ``statistic`` is ``"mean"``, ``"median"``, ``"iqm"`` or a callable mapping an (B, n) array to (B,).
    A constant sample gives the point interval ``[v, v]``.
    """
    v = check_values(values)
    _check_boot(n_boot, level)
    stat = _statistic(statistic)
    (boot,) = _resample(np.random.default_rng(seed), [v], n_boot)
    return _interval(stat(v[None].astype(float))[0], stat(boot), level, len(v))


def stratified_bootstrap(strata: Strata, aggregate: str | Aggregate = "mean", n_boot: int = N_BOOT,
                         seed: int = 0, level: float = 0.95) -> Interval:
    """An aggregate over several cells with its stratified bootstrap interval.

    Each resample draws ``n_k`` seeds with replacement within every stratum ``k``; ``aggregate`` is
    ``"mean"`` (:func:`aggregate_mean`), ``"iqm"`` (:func:`aggregate_iqm`) or a callable taking the
    list of (B, n_k) arrays (in the mapping's order) and returning (B,).
    """
    arrays = list(check_strata(strata).values())
    _check_boot(n_boot, level)
    agg = _aggregate(aggregate)
    boots = agg(_resample(np.random.default_rng(seed), arrays, n_boot))
    return _interval(agg([a[None].astype(float) for a in arrays])[0], boots, level, sum(map(len, arrays)))


def _two_groups(x: ArrayLike | Strata, y: ArrayLike | Strata) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if isinstance(x, Mapping) and isinstance(y, Mapping):
        xs, ys = _matched(x, y, ("x", "y"))
        return list(xs.values()), list(ys.values())
    if isinstance(x, Mapping) or isinstance(y, Mapping):
        raise ValueError("x and y must both be per-seed arrays or both be {stratum: values} mappings")
    return [check_values(x, "x")], [check_values(y, "y")]


def difference(x: ArrayLike | Strata, y: ArrayLike | Strata, aggregate: str | Aggregate = "mean",
               n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> Interval:
    """``agg(X) - agg(Y)`` of two independently seeded groups (e.g. HSP-DQN minus DQN success, in
    points), with its bootstrap interval.

    ``x`` and ``y`` are per-seed arrays (one cell; ``agg`` is then the mean, or the IQM with
    ``aggregate="iqm"``) or mappings with the same strata (aggregated as in :func:`stratified_bootstrap`).
    Each resample draws both groups anew (within each stratum): ``D*_b = agg(X*_b) - agg(Y*_b)``.
    """
    xs, ys = _two_groups(x, y)
    _check_boot(n_boot, level)
    agg = _aggregate(aggregate)
    rng = np.random.default_rng(seed)
    boots = agg(_resample(rng, xs, n_boot)) - agg(_resample(rng, ys, n_boot))
    point = agg([a[None].astype(float) for a in xs])[0] - agg([a[None].astype(float) for a in ys])[0]
    return _interval(point, boots, level, sum(map(len, xs)) + sum(map(len, ys)))


def _poi(xb: np.ndarray, yb: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all pairs, per row of (B, n) and (B, m) arrays."""
    out = np.empty(len(xb))
    for i in range(0, len(xb), chunk):
        a, b = xb[i:i + chunk, :, None], yb[i:i + chunk, None, :]
        out[i:i + chunk] = ((a > b).mean(axis=(1, 2)) + 0.5 * (a == b).mean(axis=(1, 2)))
    return out


def probability_of_improvement(x: ArrayLike | Strata, y: ArrayLike | Strata, n_boot: int = N_BOOT,
                               seed: int = 0, level: float = 0.95) -> Interval:
    """The probability that a seed of X beats a seed of Y, with its bootstrap interval.

    ``P(X > Y) = 1/(n m) sum_i sum_j S(x_i, y_j)``, ``S = 1`` if ``x_i > y_j``, ``1/2`` if equal, ``0``
    otherwise (the Mann-Whitney U statistic over ``n m``). With strata (same keys in both), the mean
    over strata of each stratum's ``P(X_k > Y_k)`` (rliable's definition). Resampling draws both
    groups anew within each stratum.
    """
    xs, ys = _two_groups(x, y)
    _check_boot(n_boot, level)
    rng = np.random.default_rng(seed)
    bx, by = _resample(rng, xs, n_boot), _resample(rng, ys, n_boot)
    boots = np.mean([_poi(a, b) for a, b in zip(bx, by)], axis=0)
    point = float(np.mean([_poi(a[None].astype(float), b[None].astype(float))[0] for a, b in zip(xs, ys)]))
    return _interval(point, boots, level, sum(map(len, xs)) + sum(map(len, ys)))


# ----------------------------------------------------------------------------- per-cell summaries
def summarize(values: ArrayLike, n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> Summary:
    """One cell over its seeds: mean with its bootstrap interval, median, IQM, std, range, the values."""
    v = check_values(values)
    as_int = np.issubdtype(v.dtype, np.integer)
    conv = int if as_int else float
    return Summary(
        n=len(v), mean=bootstrap_interval(v, "mean", n_boot, seed, level),
        median=float(np.median(v)), iqm=float(iqm(v)), std=float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        min=conv(v.min()), max=conv(v.max()), values=tuple(conv(a) for a in v),
    )


def mean_ci_str(values: ArrayLike, n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> str:
    """``mean`` (one value) or ``mean [lo, hi]`` (:func:`bootstrap_interval` of the mean over seeds); counts
    (integer inputs) print as integers where they are. The tables of notebooks 02 and 03 use it."""
    v = check_values(values)
    counts = all(float(x).is_integer() for x in v)

    def f(x: float) -> str:
        if counts:
            return f"{x:.0f}" if float(x).is_integer() else f"{x:.1f}"
        return f"{x:.2f}"
    if len(v) == 1:
        return f(float(v[0]))
    ci = bootstrap_interval(v, "mean", n_boot=n_boot, seed=seed, level=level)
    return f"{f(ci.estimate)} [{f(ci.lo)}, {f(ci.hi)}]"


def groups(df: pd.DataFrame, value: str, by: str | Sequence[str], seed_col: str | None = "seed",
           ) -> dict[Hashable, np.ndarray]:
    """``{cell key: per-seed values}`` from a long frame (one row per run); a seed twice in a cell is an error."""
    by = [by] if isinstance(by, str) else list(by)
    missing = [c for c in [value, *by, *([seed_col] if seed_col else [])] if c not in df.columns]
    if missing:
        raise ValueError(f"frame has no column(s) {missing}; it has {list(df.columns)}")
    if df.empty:
        raise ValueError("frame has no rows (no runs)")
    if seed_col:
        dup = df.duplicated([*by, seed_col])
        if dup.any():
            i = dup.idxmax()
            cell = ", ".join(f"{c}={df.at[i, c]}" for c in by)
            raise ValueError(f"seed {df.at[i, seed_col]} appears twice in cell ({cell})")
    key = by[0] if len(by) == 1 else by
    return {k: check_values(g[value].to_numpy(), f"{value} of cell {k!r}") for k, g in df.groupby(key, sort=True)}


def summarize_cells(df: pd.DataFrame, value: str, by: str | Sequence[str], seed_col: str | None = "seed",
                    n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """One row per cell (the ``by`` columns): n, mean, ci_lo, ci_hi, median, iqm, std, min, max, values."""
    by_cols = [by] if isinstance(by, str) else list(by)
    rows = []
    for key, v in groups(df, value, by_cols, seed_col).items():
        key = key if isinstance(key, tuple) else (key,)
        rows.append(dict(zip(by_cols, key)) | summarize(v, n_boot, seed, level).as_dict())
    out = pd.DataFrame(rows)
    out["n"] = out["n"].astype(int)
    return out


# ----------------------------------------------------------------------------- curves against a reference
@dataclass(frozen=True)
class CurveDistance:
    """Mean absolute difference (points) between per-block curves and a reference, over seeds."""

    distance: Interval  # over seeds (stratified over groups when several)
    per_seed: dict[Hashable, tuple[float, ...]]  # per group: each seed's mean |curve - reference|
    per_block: dict[Hashable, pd.Series]  # per group: mean over seeds of curve - reference, signed


def _curve_frame(curves: pd.DataFrame | np.ndarray, reference: pd.Series | ArrayLike, name: str
                 ) -> tuple[np.ndarray, np.ndarray, pd.Index]:
    if isinstance(curves, pd.DataFrame):
        if not isinstance(reference, pd.Series):
            raise ValueError(f"{name}: curves is a frame (columns = blocks), so the reference must be a Series indexed by block")
        cols, ref_idx = list(map(str, curves.columns)), list(map(str, reference.index))
        if set(cols) != set(ref_idx):
            raise ValueError(f"{name}: blocks differ: curves only {sorted(set(cols) - set(ref_idx))}, "
                             f"reference only {sorted(set(ref_idx) - set(cols))}")
        ref = pd.Series(reference.to_numpy(), index=ref_idx)
        frame = curves.set_axis(cols, axis=1)[ref_idx]
        c, r, idx = frame.to_numpy(float), ref.to_numpy(float), pd.Index(ref_idx, name="block")
    else:
        c, r = np.asarray(curves, float), np.asarray(reference, float)
        if c.ndim != 2 or r.ndim != 1 or c.shape[1] != len(r):
            raise ValueError(f"{name}: curves must be (seeds, blocks) and the reference (blocks,), got {c.shape} and {r.shape}")
        idx = pd.RangeIndex(len(r), name="block")
    if c.size == 0:
        raise ValueError(f"{name}: empty group (no seeds or no blocks)")
    for what, a in (("curves", c), ("reference", r)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: {what} contain NaN or inf (a block without episodes?)")
    return c, r, idx


def curve_distance(curves: pd.DataFrame | np.ndarray | Mapping[Hashable, pd.DataFrame | np.ndarray],
                   reference: pd.Series | ArrayLike | Mapping[Hashable, pd.Series | ArrayLike],
                   n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> CurveDistance:
    """Distance of per-block training success curves (percent) from a reference curve (the paper's).

    For seed ``s`` with block values ``c_{s,b}`` and reference ``r_b`` over ``B`` blocks,
    ``d_s = (1/B) sum_b |c_{s,b} - r_b|`` (percentage points); the estimate is ``mean_s d_s`` with its
    bootstrap interval over seeds. ``curves`` is a (seeds, blocks) array with an array reference of
    the same length, or a frame (one row per seed, columns = block labels such as ``"501-1000"``) with a
    Series reference indexed by the same labels (a missing or extra block is an error).

    Several groups (e.g. both algorithms): mappings with the same keys; the estimate is the mean over
    groups of each group's mean ``d_s``, with the stratified bootstrap interval (seeds within groups).
    """
    curve_map: Mapping[Hashable, pd.DataFrame | np.ndarray]
    ref_map: Mapping[Hashable, pd.Series | ArrayLike]
    if isinstance(curves, Mapping) and isinstance(reference, Mapping):
        curve_map, ref_map = curves, reference
    elif not isinstance(curves, Mapping) and not isinstance(reference, Mapping):
        curve_map, ref_map = {"all": curves}, {"all": reference}
    else:
        raise ValueError("curves and reference must both be single curves or both be {group: ...} mappings")
    if set(curve_map) != set(ref_map):
        raise ValueError(f"mismatched strata: curves only {sorted(map(str, set(curve_map) - set(ref_map)))}, "
                         f"reference only {sorted(map(str, set(ref_map) - set(curve_map)))}")
    per_seed, per_block = {}, {}
    for k in curve_map:
        c, r, idx = _curve_frame(curve_map[k], ref_map[k], f"group {k!r}")
        per_seed[k] = tuple(float(v) for v in np.abs(c - r).mean(axis=1))
        per_block[k] = pd.Series((c - r).mean(axis=0), index=idx, name="mean_diff_pts")
    interval = stratified_bootstrap(per_seed, "mean", n_boot, seed, level)
    return CurveDistance(interval, per_seed, per_block)


def seed_to_seed_distance(curves: pd.DataFrame | np.ndarray | Mapping[Hashable, pd.DataFrame | np.ndarray]) -> float:
    """How far two runs of the same kind lie apart: the floor of :func:`curve_distance`.

    For the seeds of one group with block values ``c_{s,b}``, the mean over all pairs ``s != t`` of
    ``(1/B) sum_b |c_{s,b} - c_{t,b}|`` (percentage points); with several groups, the mean over groups (as
    :func:`curve_distance` averages them). When the reference is itself one run drawn from the same
    distribution as the curves, the expected :func:`curve_distance` equals this number, so a distance
    near it is as close as a single reference run allows. NaN when a group has fewer than two seeds
    (no pair); columns are taken in the order given (align frames by block first).
    """
    groups = curves if isinstance(curves, Mapping) else {"all": curves}
    if not groups:
        raise ValueError("seed_to_seed_distance: no groups")
    means = []
    for k, c in groups.items():
        a = np.asarray(c.to_numpy(float) if isinstance(c, pd.DataFrame) else c, float)
        if a.ndim != 2 or a.size == 0:
            raise ValueError(f"group {k!r}: curves must be a non-empty (seeds, blocks) array, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"group {k!r}: curves contain NaN or inf (a block without episodes?)")
        if len(a) < 2:
            return float("nan")
        d = np.abs(a[:, None, :] - a[None, :, :]).mean(axis=2)  # (seeds, seeds), zero diagonal
        means.append(d[~np.eye(len(a), dtype=bool)].mean())
    return float(np.mean(means))


# ----------------------------------------------------------------------------- small-n tests and intervals
MAX_EXACT_SPLITS = 200_000
N_PERMUTATIONS = 100_000


@dataclass(frozen=True)
class PermutationResult:
    """A two-sided permutation test of ``mean(x) - mean(y)`` (two independently seeded groups)."""

    difference: float  # mean(x) - mean(y), observed
    p_value: float
    exact: bool  # True: every split of the pooled values enumerated; False: seeded Monte Carlo
    n_splits: int  # splits enumerated, or random permutations drawn
    n_x: int
    n_y: int
    method: str  # in words, for a table

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def permutation_test(x: ArrayLike, y: ArrayLike, max_exact: int = MAX_EXACT_SPLITS,
                     n_resamples: int = N_PERMUTATIONS, seed: int = 0) -> PermutationResult:
    """Two-sided permutation test of the difference in means of two independent groups of per-seed values.

    Under the null hypothesis (both groups drawn from one distribution) every split of the ``n + m`` pooled
    values into groups of ``n`` and ``m`` is equally likely. ``p`` is the share of splits whose
    ``|mean(X') - mean(Y')|`` is at least the observed ``|mean(x) - mean(y)|`` (up to 1e-9 of rounding).
    When ``C(n + m, n) <= max_exact`` every split is enumerated (``exact=True``; 10 against 10 seeds is
    184,756 splits); otherwise ``n_resamples`` random permutations drawn with
    ``numpy.random.default_rng(seed)`` and ``p = (hits + 1) / (n_resamples + 1)`` (the observed split
    counted once, so ``p > 0``; ``exact=False`` and ``method`` says so)."""
    from itertools import combinations
    from math import comb

    xv, yv = check_values(x, "x").astype(float), check_values(y, "y").astype(float)
    pooled = np.concatenate([xv, yv])
    n, m = len(xv), len(yv)
    total = float(pooled.sum())
    obs = float(xv.mean() - yv.mean())
    tol = 1e-9 * max(1.0, float(np.abs(pooled).max()))
    splits = comb(n + m, n)
    if splits <= max_exact:
        idx = np.fromiter((i for c in combinations(range(n + m), n) for i in c), dtype=np.int64,
                          count=splits * n).reshape(splits, n)
        sx = pooled[idx].sum(axis=1)
        d = sx / n - (total - sx) / m
        p = float(np.mean(np.abs(d) >= abs(obs) - tol))
        return PermutationResult(obs, p, True, int(splits), n, m, f"exact: all {splits} splits")
    rng = np.random.default_rng(seed)
    hits = 0
    for start in range(0, n_resamples, 10_000):
        b = min(10_000, n_resamples - start)
        perm = np.argsort(rng.random((b, n + m)), axis=1)[:, :n]
        sx = pooled[perm].sum(axis=1)
        d = sx / n - (total - sx) / m
        hits += int(np.sum(np.abs(d) >= abs(obs) - tol))
    p = (hits + 1) / (n_resamples + 1)
    return PermutationResult(obs, float(p), False, int(n_resamples), n, m,
                             f"Monte Carlo: {n_resamples} seeded permutations of {splits} splits")


def _binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p), summed in log space (no overflow for large n)."""
    from math import exp, lgamma, log

    if k < 0:
        return 0.0
    if k >= n:
        return 1.0
    if p <= 0:
        return 1.0
    if p >= 1:
        return 0.0
    lp, lq = log(p), log(1 - p)
    base = lgamma(n + 1)
    return float(min(1.0, sum(exp(base - lgamma(i + 1) - lgamma(n - i + 1) + i * lp + (n - i) * lq)
                              for i in range(k + 1))))


def _bisect(f: Callable[[float], float], target: float, increasing: bool) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(100):
        mid = (lo + hi) / 2
        if (f(mid) < target) == increasing:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def clopper_pearson_bisect(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """:func:`clopper_pearson`'s bounds by bisection on the binomial CDF (no scipy needed)."""
    alpha = 1 - level
    lo = 0.0 if k == 0 else _bisect(lambda p: 1 - _binom_cdf(k - 1, n, p), alpha / 2, increasing=True)
    hi = 1.0 if k == n else _bisect(lambda p: _binom_cdf(k, n, p), alpha / 2, increasing=False)
    return lo, hi


def clopper_pearson(k: int, n: int, level: float = 0.95) -> Interval:
    """Exact (Clopper-Pearson) interval of a binomial proportion: ``k`` successes in ``n`` trials.

    ``lo`` solves ``P(X >= k | p) = alpha/2`` (0 when ``k = 0``), ``hi`` solves ``P(X <= k | p) = alpha/2``
    (1 when ``k = n``), ``alpha = 1 - level``; equivalently the ``alpha/2`` quantile of Beta(k, n-k+1) and
    the ``1 - alpha/2`` quantile of Beta(k+1, n-k). scipy's beta quantiles when scipy is installed, else a
    bisection on the binomial CDF (:func:`clopper_pearson_bisect`). E.g. 5 of 5: ``lo = 0.025^(1/5) = 0.478``,
    so the failure rate's upper bound is 52.2%. ``estimate = k / n``, ``n`` the trials."""
    for name, v in (("k", k), ("n", n)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"{name}={v!r} must be an integer")
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if not 0 < level < 1:
        raise ValueError(f"level={level!r} must lie strictly between 0 and 1 (e.g. 0.95)")
    k, n = int(k), int(n)
    try:
        from scipy.stats import beta
    except ImportError:
        lo, hi = clopper_pearson_bisect(k, n, level)
    else:
        alpha = 1 - level
        lo = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
        hi = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return Interval(k / n, float(lo), float(hi), float(level), n)


def quantile_of(value: float, values: ArrayLike) -> float:
    """The share of ``values`` at or below ``value``, ties counted half (mid-rank):
    ``(#{v < value} + #{v == value} / 2) / n``; 0 below every value, 1 above every value."""
    v = check_values(values).astype(float)
    return float((np.sum(v < value) + 0.5 * np.sum(v == value)) / len(v))


def nearest_within(value: float, values: ArrayLike, tol: float) -> tuple[float, float, bool]:
    """The value of ``values`` nearest to ``value``, its absolute distance, and whether that is ``<= tol``."""
    v = check_values(values).astype(float)
    i = int(np.argmin(np.abs(v - value)))
    dist = float(abs(v[i] - value))
    return float(v[i]), dist, bool(dist <= tol)
