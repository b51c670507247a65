"""The golden training logs guard the training semantics: today's code reproduces them (bit for bit on the
CPU that wrote them under the arithmetic that wrote them, within the tolerance elsewhere and under another
arithmetic of the same semantics), another ISA's rounding passes, a real change fails."""
import os
import subprocess
import sys

import pytest

from hsp_lib.kit.machine import machine_record
from hsp_lib.rl import golden, rundir, training
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.study import READINGS

META = golden.golden_meta()
SAME_MACHINE = all(META["machine"].get(k) == machine_record().get(k) for k in rundir.BIT_KEYS)
GOLDEN_ARITHMETIC = rundir.arithmetic_of(META)
SAME_BITS = rundir.same_bits_expected(META, machine_record(), rundir.TRAINING_ARITHMETIC)
"""Today's training gives the golden bits: the same machine and the arithmetic that wrote them."""
FAST = {"a-dqn", "e-dqn", "g-dqn"}  # the batched loss readings, a target network, per-episode and per-update decay


def test_the_golden_logs_are_todays_semantics_and_cover_every_reading_and_algorithm():
    assert META["semantics"] == rundir.TRAINING_SEMANTICS
    assert set(META["cases"]) == set(golden.case_names())
    assert {n.split("-", 1)[0] for n in META["cases"]} == set(READINGS)
    for name, cfg in META["cases"].items():  # the committed configs (new defaulted fields filled in) train today
        assert golden.case_config(name) == DQNConfig.from_dict(cfg), name
    for name in golden.case_names():
        rows = golden.read_golden(name)
        assert len(rows) == META["cases"][name]["n_episodes"]
        assert sum(1 for r in rows if r["mean_loss"]) >= 2


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n in FAST else pytest.mark.slow) for n in golden.case_names()])
def test_todays_training_reproduces_the_golden_log(name):
    today = golden.train_case(name)
    result = golden.compare(golden.read_golden(name), today)
    assert not result, f"{name}: {len(result.mismatches)} mismatches, first {result.mismatches[0]}"
    if SAME_BITS:  # the same CPU, ISA, numeric packages and arithmetic: the same bits, every episode compared
        assert today == golden.read_golden(name) and result.compared == result.episodes


@pytest.mark.parametrize("name", sorted(FAST))
def test_the_golden_arithmetic_reproduces_the_golden_log_bit_for_bit_on_its_machine(name):
    """The trainer still computes with the arithmetic that wrote the golden logs (the committed runs' too),
    and on their machine it gives their bits."""
    if not SAME_MACHINE:
        pytest.skip(f"the golden logs were made on another machine ({META['machine'].get('cpu')}, "
                    f"{META['machine'].get('isa')}): bits are promised there only")
    today = golden.train_case(name, arithmetic=GOLDEN_ARITHMETIC)
    assert today == golden.read_golden(name)


def _scaled_loss(monkeypatch, factor):
    for key, f in list(training.LOSS_SCALE.items()):
        monkeypatch.setitem(training.LOSS_SCALE, key, lambda b, f=f: f(b) * factor)


@pytest.mark.parametrize("name", ["a-dqn", "d-dqn", "g-hsp-dqn"])
def test_a_loss_scale_off_by_1e_3_fails(monkeypatch, name):
    _scaled_loss(monkeypatch, 1.001)
    result = golden.compare(golden.read_golden(name), golden.train_case(name))
    assert result and result.mismatches[0].column == "mean_loss"


def test_a_changed_epsilon_schedule_fails(monkeypatch):
    end = training.PopulationTrainer._end_episode

    def end_episode(self, m, success, t0):  # an extra 0.9999 per episode on top of the configured decay
        end(self, m, success, t0)
        self.members[m].epsilon *= 0.9999

    monkeypatch.setattr(training.PopulationTrainer, "_end_episode", end_episode)
    result = golden.compare(golden.read_golden("g-dqn"), golden.train_case("g-dqn"))
    assert result and result.mismatches[0].column == "epsilon" and result.mismatches[0].episode == 2


def test_a_tiny_rounding_difference_passes_and_the_comparison_stops_where_runs_drift_apart():
    rows = golden.read_golden("a-dqn")
    nudged = [dict(r) for r in rows]
    for r in nudged:
        if r["mean_loss"]:
            r["mean_loss"] = f"{float(r['mean_loss']) * (1 + 3e-7):.8f}"
    assert not golden.compare(rows, nudged)
    drift = [dict(r) for r in rows]
    drift[-1]["steps"] = "17"  # an argmax flipped after the losses drifted apart: not compared
    drift[-2]["mean_loss"] = f"{float(drift[-2]['mean_loss']) * 1.002:.8f}"  # within the widened tolerance
    result = golden.compare(rows, drift)
    assert not result and result.compared == len(rows) - 1


@pytest.mark.slow
def test_another_isa_rounds_differently_and_still_passes():
    """torch's portable kernels instead of this CPU's vector ones: last-bit differences that grow over the
    episodes, as between two CPUs, and the golden comparison accepts them."""
    code = ("import json, sys; from hsp_lib.rl import golden; "
            "print(json.dumps({n: golden.train_case(n) for n in sys.argv[1:]}))")
    names = ["a-dqn", "g-hsp-dqn"]
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "default"}
    out = subprocess.run([sys.executable, "-c", code, *names], env=env, capture_output=True, text=True, check=True)
    import json

    other = json.loads(out.stdout.strip().splitlines()[-1])
    differs = False
    for n in names:
        result = golden.compare(golden.read_golden(n), other[n])
        assert not result, f"{n} under the default ISA: {result.mismatches[0]}"
        differs |= other[n] != golden.read_golden(n)
    if machine_record()["isa"] in ("AVX2", "AVX512") and SAME_MACHINE:
        assert differs, "the default ISA should round differently from the vector kernels here"


@pytest.mark.slow
def test_the_writer_refuses_new_golden_logs_under_an_unchanged_key(tmp_path, monkeypatch):
    golden.write(["a-dqn"], folder=tmp_path)
    assert golden.golden_meta(tmp_path)["semantics"] == rundir.TRAINING_SEMANTICS
    _scaled_loss(monkeypatch, 1.001)
    with pytest.raises(ValueError, match="bump TRAINING_SEMANTICS"):
        golden.write(["a-dqn"], folder=tmp_path)
    monkeypatch.setattr(rundir, "TRAINING_SEMANTICS", "hsp-train-2")
    golden.write(["a-dqn"], folder=tmp_path)
    assert golden.golden_meta(tmp_path)["semantics"] == "hsp-train-2"
