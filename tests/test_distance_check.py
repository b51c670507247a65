"""The distance levels on the empty room: the cell's plan differs from the squares' cell in its levels alone,
and the comparison says nothing below its seed minimum."""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from hsp_lib.kit import stats
from hsp_lib.rl import distance_check as dc
from hsp_lib.rl.study.plan import PROFILE_READING


def test_plan_differs_from_the_squares_cell_in_the_level_function_alone():
    runs = dc.distance_runs()
    assert list(runs) == [f"empty-distance/{PROFILE_READING}/16x16/hsp-distance/seed{k}" for k in range(dc.SEEDS)]
    ref = dc.reference_runs()
    squares = [c for c in ref.values() if c.algorithm == "hsp-dqn"]
    assert len(squares) == 10 and sum(c.algorithm == "dqn" for c in ref.values()) == 20
    for cfg in runs.values():
        assert cfg.algorithm == "hsp-distance" and cfg.size == 16
        dc.check_same_but_levels(cfg, squares[0])
    other = dataclasses.replace(next(iter(runs.values())), gamma=0.9)
    with pytest.raises(ValueError, match="gamma"):
        dc.check_same_but_levels(other, squares[0])
    with pytest.raises(ValueError, match="seeds"):
        dc.distance_runs(0)


def _frame(algorithm: str, values) -> pd.DataFrame:
    return pd.DataFrame({"algorithm": algorithm, "seed": range(len(values)), "success_pct": values})


def test_compare_quotes_an_interval_and_a_test_only_from_enough_seeds():
    ref = pd.concat([_frame("hsp-dqn", [96.0, 99.0, 97.0, 95.0, 98.0]), _frame("dqn", [0.0, 44.0, 92.0, 0.0, 88.0, 23.0])])
    few = dc.compare(_frame("hsp-distance", [90.0, 91.0, 92.0, 93.0]), ref, n_boot=500)
    assert list(few.claim) == ["not answered yet"] * 2
    assert few.ci_lo.isna().all() and few.p.isna().all() and list(few.n) == ["4/5", "4/6"]
    assert few.difference.iloc[0] == pytest.approx(91.5 - 97.0)
    assert "not answered yet" in dc.verdict_lines(few)[0]

    x = [80.0, 82.0, 85.0, 81.0, 84.0]
    t = dc.compare(_frame("hsp-distance", x), ref, n_boot=500)
    row = t.set_index("comparison").loc["distance minus squares"]
    assert row.difference == pytest.approx(np.mean(x) - 97.0)
    assert row.p == pytest.approx(stats.permutation_test(x, [96.0, 99.0, 97.0, 95.0, 98.0]).p_value)
    assert bool(row.exact) and row.ci_lo <= row.difference <= row.ci_hi
    assert row.claim == "reversed"  # every distance seed below every squares seed: p = 2/252
    assert row.distance_values == "80.0 82.0 85.0 81.0 84.0"
    assert "p = 0.00794 (exact; seeds 5/5): reversed" in dc.verdict_lines(t)[0]
    section = dc.section(t, 5, 10)
    assert "5 of 10" in section and "(partial)" in section and "p = 0.00794" in section


def test_cli_status_and_bad_input(tmp_path, capsys):
    assert dc.main(["--root", str(tmp_path), "--status"]) == 0
    assert "0 of 10 runs finished, 10 open" in capsys.readouterr().out
    assert dc.main(["--root", str(tmp_path), "--seeds", "0", "--status"]) == 2
    assert "seeds = 0 must be a positive integer" in capsys.readouterr().err
