"""The skeptic's check retrains committed runs: same bits where the machine is the same, a defect otherwise."""
import gzip
import shutil

from hsp_lib.rl import recheck
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer


def test_retraining_a_run_gives_its_bits_back_and_a_tampered_log_is_a_defect(tmp_path, capsys):
    cfg = DQNConfig(size=8, algorithm="dqn", n_episodes=4, checkpoint_every=4)
    run = tmp_path / "8x8/dqn/seed0"
    Trainer(cfg, run).train(progress=False)
    shutil.copytree(run, tmp_path / "8x8/dqn/seed1")  # a second committed seed of the cell
    r = recheck.recheck(run)
    assert r.same_bits and r.expected == "same CPU" and not r.defect and r.cell_n == 2 and r.in_cell_range
    assert r.success_pct == r.committed_pct
    lines = gzip.open(run / "log.csv.gz", "rt").read().splitlines()
    cols = lines[1].split(",")
    cols[5] = str(int(cols[5]) - 1)  # one episode's step count changed
    with gzip.open(run / "log.csv.gz", "wt") as fh:
        fh.write("\n".join([lines[0], ",".join(cols), *lines[2:]]) + "\n")
    assert recheck.main([str(run)]) == 1
    out = capsys.readouterr().out
    assert "bits differ (machine: same CPU)" in out and "DEFECT" in out and "1 defects" in out
    assert recheck.main(["--random", "1", "--root", str(tmp_path / "none")]) == 2
