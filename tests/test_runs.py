import numpy as np
import pandas as pd
import pytest

from hsp_lib.rl import evaluation as ev
from hsp_lib.rl.rundir import grid_name, run_name
from hsp_lib.rl.runs import algos_for, block_summary, success_summary


def test_run_names():
    assert run_name(16, "hsp-dqn", 0) == "16x16/hsp-dqn/seed0"
    assert run_name(8, "dqn") == "8x8/dqn" and grid_name(8) == "8x8"
    assert algos_for(16, ["dqn", "hsp-dqn", "hsp-gated"], ["16x16/hsp-gated"]) == ["dqn", "hsp-dqn"]
    assert algos_for(8, ["dqn", "hsp-gated"], ["16x16/hsp-gated"]) == ["dqn", "hsp-gated"]


def _eval(successes, steps, optimal):
    return pd.DataFrame({"success": np.array(successes, bool), "steps": steps, "optimal": optimal})


def test_success_summary_over_seeds():
    a = _eval([1, 1, 0, 1], [4, 6, 50, 3], [2, 3, 5, 3])
    b = _eval([1, 0, 0, 1], [2, 50, 50, 6], [2, 3, 5, 3])
    row = success_summary([a, b])
    assert row["starts"] == 4
    assert row["success_rate_mean"] == pytest.approx(62.5)
    assert row["path_over_optimal_mean"] == pytest.approx((13 / 8 + 8 / 5) / 2)
    assert row["succeeded"] == ev.mean_ci_str([3, 2]) and row["success_rate_pct"] == ev.mean_ci_str([75.0, 50.0])
    none = success_summary([_eval([0, 0], [50, 50], [2, 3])])
    assert none["path_over_optimal"] == "n/a" and none["path_over_optimal_mean"] is None
    with pytest.raises(ValueError, match="at least one"):
        success_summary([])


def test_block_summary_over_seeds():
    logs = [pd.DataFrame({"episode": np.arange(1, 1001), "steps": np.full(1000, s), "success": np.arange(1000) % (2 + s) == 0,
                          "epsilon": np.linspace(1, 0.5, 1000), "reward": 0.0}) for s in (1, 2)]
    per = [ev.block_table(lg) for lg in logs]
    table, rates = block_summary(per)
    assert list(table.episodes) == list(per[0].episodes) and len(rates) == len(per[0])
    assert rates[0] == pytest.approx((per[0].success_rate_pct.iloc[0] + per[1].success_rate_pct.iloc[0]) / 2)
    assert table.total_steps.iloc[1] == ev.mean_ci_str([per[0].total_steps.iloc[1], per[1].total_steps.iloc[1]])
