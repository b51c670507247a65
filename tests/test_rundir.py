"""The run folder: one name, one state, one config check, and which committed runs count as finished."""
import json
from pathlib import Path

import pytest

from hsp_lib.rl import rundir, study, sweep
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer

REPO = Path(__file__).resolve().parents[1]
TINY = dict(size=8, algorithm="dqn", n_episodes=3, checkpoint_every=2)


def test_one_naming_for_runs_sweeps_and_studies():
    cfg = DQNConfig(size=16, algorithm="hsp-dqn", seed=3, gamma=0.9)
    assert rundir.run_name(16, "hsp-dqn", 3) == rundir.config_run_name(cfg) == "16x16/hsp-dqn/seed3"
    assert rundir.run_name(16, "hsp-dqn") == "16x16/hsp-dqn"
    assert rundir.config_run_name(cfg, ["gamma", "hidden"]) == "16x16/hsp-dqn/gamma=0.9,hidden=512-256-64/seed3"
    assert study.run_name("8x8", "a", cfg) == "8x8/a/16x16/hsp-dqn/seed3"
    assert list(sweep.as_runs([cfg, DQNConfig(size=16, algorithm="hsp-dqn", seed=3, gamma=0.95)])) == [
        "16x16/hsp-dqn/gamma=0.9/seed3", "16x16/hsp-dqn/gamma=0.95/seed3"]


def test_states_open_finished_stale_and_foreign(tmp_path):
    cfg = DQNConfig(**TINY)
    d = tmp_path / "run"
    assert rundir.run_state(d, cfg) == "open"
    Trainer(cfg, d).train(progress=False, stop_after=2)
    assert rundir.run_state(d, cfg) == "open" and not rundir.is_finished(d, cfg)  # a checkpoint, not finished
    Trainer(cfg, d).train(progress=False)
    assert rundir.run_state(d, cfg) == "finished" and rundir.is_finished(d, cfg)
    assert rundir.split_runs({"run": cfg}, tmp_path) == (["run"], [])
    (d / "model.pt").unlink()  # the weights are optional (a study commits its Q-values only)
    assert rundir.is_finished(d, cfg)
    with pytest.raises(rundir.RunFolderError, match=r"different config \{'gamma': \(0.95, 0.9\)\}"):
        rundir.run_state(d, DQNConfig(**TINY, gamma=0.9))
    summary = json.loads((d / "summary.json").read_text())
    (d / "summary.json").write_text(json.dumps({**summary, "semantics": "hsp-train-0"}))
    assert rundir.run_state(d, cfg) == "stale"
    with pytest.raises(rundir.StaleRunError, match="hsp-train-0"):
        rundir.is_finished(d, cfg)
    (d / "summary.json").write_text('{"episodes": 3,')
    with pytest.raises(rundir.RunFolderError, match="summary.json: not readable JSON"):
        rundir.run_state(d, cfg)


def test_legacy_fingerprints_map_to_their_semantics():
    assert rundir.semantics_of({"semantics": "hsp-train-1", "code": "x"}) == "hsp-train-1"
    assert rundir.semantics_of({"code": "b4e22facaed1b4e4"}) == rundir.TRAINING_SEMANTICS
    assert rundir.semantics_of({"code": "ace4846e6856b742"}) is None  # the archived runs stay stale
    assert rundir.semantics_of({}) is None


def test_docstrings_new_defaulted_fields_and_lock_bumps_leave_committed_runs_valid(monkeypatch):
    """What the old byte fingerprint voided: none of it is part of a run's state now."""
    import dataclasses

    d = REPO / "results/runs/8x8/dqn/seed0"
    cfg = rundir.read_config(d)
    assert rundir.run_state(d, cfg) == "finished"
    # a new DQNConfig field whose default keeps today's behaviour: old config.json files read with it
    fields = [(f.name, f.type, dataclasses.field(default=f.default)) for f in dataclasses.fields(DQNConfig)]
    Extended = dataclasses.make_dataclass("DQNConfig", [*fields, ("new_choice", str, dataclasses.field(default="today"))],
                                          bases=(DQNConfig,))
    monkeypatch.setattr(rundir, "DQNConfig", Extended)
    ext = Extended(**cfg.to_dict())
    assert rundir.run_state(d, ext) == "finished"
    # no code file and no lock is read to judge a run: editing a docstring or bumping ruff cannot void it
    real_text, real_bytes = Path.read_text, Path.read_bytes

    def guard(real):
        def read(self, *a, **k):
            assert self.suffix != ".py" and self.name != "environment.txt", f"run state read {self}"
            return real(self, *a, **k)
        return read

    monkeypatch.setattr(Path, "read_text", guard(real_text))
    monkeypatch.setattr(Path, "read_bytes", guard(real_bytes))
    assert rundir.run_state(d, ext) == "finished"


def test_every_committed_run_is_finished_under_todays_semantics():
    """Notebook 02's runs and the study's: every summary names today's semantics (directly or by its legacy
    fingerprint), and none is stale. A study run still training is committed open, with the checkpoint that
    resumes it (its summary is the partial one its last save wrote): open, never stale, never unresumable."""
    summaries = sorted((REPO / "results/runs").glob("*/*/seed*/summary.json"))
    summaries += sorted((REPO / "results/study/runs").glob("**/seed*/summary.json"))
    assert len(summaries) >= 230
    n_open = 0
    for path in summaries:
        cfg = rundir.read_config(path.parent)
        state = rundir.run_state(path.parent, cfg)
        if state == "open" and "study" in path.parts:
            assert (path.parent / "checkpoint.pt").is_file(), f"{path.parent}: open without its checkpoint"
            assert rundir.read_summary(path.parent)["episodes"] < cfg.n_episodes, path
            n_open += 1
            continue
        assert state == "finished", path
    assert n_open <= 4  # the few runs a session stops mid-training, not a study committed half done
