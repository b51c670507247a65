"""The empty-room trainer with the rooms' samplers (distance levels, reverse curriculum): a few episodes."""
import pandas as pd
import pytest

from hsp_lib.rl import rooms as R
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer

TINY = dict(size=8, n_episodes=4, checkpoint_every=2, memory=200, learning_starts=64, max_steps=20)


@pytest.mark.parametrize("algorithm", ["hsp-distance", "hsp-distance-gated", "reverse"])
def test_new_algorithms_train_and_resume_on_the_empty_room(tmp_path, algorithm):
    cfg = DQNConfig(algorithm=algorithm, seed=2, **TINY)
    Trainer(cfg, tmp_path / "full").train(progress=False)
    Trainer(cfg, tmp_path / "cut").train(progress=False, stop_after=3)  # checkpoint at 2, the sampler's state in it
    Trainer(cfg, tmp_path / "cut").train(progress=False)
    a, b = (pd.read_csv(tmp_path / k / "log.csv").drop(columns=["wall_s"]) for k in ("full", "cut"))
    pd.testing.assert_frame_equal(a, b)
    lay = R.empty_layout("empty-8x8")
    d = R.cell_distance(lay)
    near = a[["start_x", "start_y"]].apply(lambda r: d[r.start_x, r.start_y], axis=1)
    assert len(a) == 4 and (near <= 5).all()  # the first level / first expansion: near the goal


def test_unknown_algorithm_names_the_choices():
    with pytest.raises(ValueError, match="'algorithm' = 'hsp-rings': must be 'dqn'.*'reverse'"):
        DQNConfig(algorithm="hsp-rings")
