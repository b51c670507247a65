"""Training DQN and HSP-DQN: one loop for both, read top to bottom.

A run lives in a folder: ``config.json`` (the :class:`~hsp_lib.rl.agent.DQNConfig`), ``log.csv`` (one
row per episode: episode, level, start, steps, reward, success, epsilon, mean loss, wall seconds),
``checkpoint.pt`` (everything needed to resume: networks, optimiser, replay memory, random generator
states, epsilon, curriculum) and, when finished, ``model.pt`` (the Q-network's ``state_dict``).
A run killed mid-way resumes from its last checkpoint and produces the same log as an uninterrupted
one (apart from the wall-time column). Same seed on CPU gives bit-identical logs.
"""
from __future__ import annotations

import copy
import csv
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .agent import DQNConfig, QNetwork, ReplayMemory
from .curriculum import make_sampler
from .fastgrid import BatchedGrid

LOG_FIELDS = ["episode", "level", "start_x", "start_y", "start_dir", "steps", "reward", "success",
              "epsilon", "mean_loss", "wall_s"]
CHECKPOINT_FORMAT = "hsp-kit-checkpoint-v1"


def seed_everything(seed: int) -> np.random.Generator:
    """The one place a run is seeded: torch (network init) and the numpy generator (everything else)."""
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


class Trainer:
    def __init__(self, cfg: DQNConfig, out_dir: str | Path):
        self.cfg = cfg
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(1)  # measured faster than 2 threads for this MLP on 2 cores
        torch.set_flush_denormal(True)  # RMSprop averages of never-used weights decay into slow denormals
        self.rng = seed_everything(cfg.seed)
        self.net = QNetwork(cfg.size, cfg.hidden)
        self.target = copy.deepcopy(self.net) if cfg.target_update > 0 else self.net
        self.opt = torch.optim.RMSprop(self.net.parameters(), lr=cfg.lr, alpha=cfg.rms_rho, eps=cfg.rms_eps)
        self.memory = ReplayMemory(cfg.memory)
        self.sampler = make_sampler(cfg.size, cfg.algorithm, cfg.gate_threshold, cfg.gate_window)
        self.env = BatchedGrid(cfg.size, 1, cfg.max_steps)
        self.epsilon = cfg.eps_start
        self.episode = 0  # episodes completed
        self.updates = 0
        self.env_steps = 0
        self.wall_s = 0.0

    # ------------------------------------------------------------------ one gradient update
    def update(self) -> float:
        cfg = self.cfg
        s, a, r, s2, done = self.memory.sample(self.rng, cfg.batch_size)
        with torch.no_grad():
            q_next = self.target.q_states(s2).max(1).values
            y = r + cfg.gamma * q_next * (1 - done)
        q = self.net.q_states(s).gather(1, a[:, None]).squeeze(1)
        loss = F.mse_loss(q, y, reduction=cfg.loss_reduction)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        if cfg.target_update and self.updates % cfg.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        return loss.item()

    def act(self, state: np.ndarray) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(3))
        with torch.no_grad():
            return int(self.net.q_states(torch.from_numpy(state[None])).argmax(1)[0])

    # ------------------------------------------------------------------ one episode
    def run_episode(self) -> dict[str, Any]:
        cfg = self.cfg
        ep = self.episode + 1
        start, level, opened = self.sampler.start(ep, self.rng)
        if opened:
            self.epsilon = max(self.epsilon, cfg.eps_level)  # re-explore the newly opened ring
        eps_used = self.epsilon
        self.env.reset(start[None])
        s = start.copy()
        losses, ret, success = [], 0.0, False
        while True:
            a = self.act(s)
            _, r, term, trunc = self.env.step(np.array([a]))
            s2 = self.env.states[0].copy()
            done = bool(term[0]) or (bool(trunc[0]) and not cfg.bootstrap_timeout)
            self.memory.push(s, a, r[0], s2, done)
            self.env_steps += 1
            if len(self.memory) >= max(cfg.learning_starts, cfg.batch_size) and self.env_steps % cfg.train_every == 0:
                losses.append(self.update())
            ret += float(r[0])
            s = s2
            if term[0] or trunc[0]:
                success = bool(term[0])
                break
        self.sampler.record(success)
        self.episode = ep
        self.epsilon = max(cfg.eps_min, self.epsilon * cfg.eps_decay)
        return {"episode": ep, "level": level + 1, "start_x": int(start[0]), "start_y": int(start[1]),
                "start_dir": int(start[2]), "steps": int(self.env.steps[0]), "reward": round(ret, 6),
                "success": int(success), "epsilon": round(eps_used, 6),
                "mean_loss": round(float(np.mean(losses)), 8) if losses else "", "wall_s": 0.0}

    # ------------------------------------------------------------------ the run
    def train(self, resume: bool = True, progress: bool = True, position: int = 0,
              stop_after: int | None = None) -> dict[str, Any]:
        """Train to ``cfg.n_episodes`` (or stop after ``stop_after`` episodes, for tests of resuming)."""
        from tqdm.auto import tqdm

        (self.out / "config.json").write_text(self.cfg.to_json() + "\n")
        ckpt = self.out / "checkpoint.pt"
        log_path = self.out / "log.csv"
        if resume and ckpt.exists():
            self.load_checkpoint(ckpt)
            _truncate_log(log_path, self.episode)
        else:
            with open(log_path, "w", newline="") as fh:
                csv.DictWriter(fh, LOG_FIELDS).writeheader()
        t0 = time.perf_counter() - self.wall_s
        bar = tqdm(total=self.cfg.n_episodes, initial=self.episode, position=position, mininterval=2,
                   desc=f"{self.cfg.algorithm} {self.cfg.size}x{self.cfg.size} seed {self.cfg.seed}", disable=not progress)
        last = self.cfg.n_episodes if stop_after is None else min(self.cfg.n_episodes, self.episode + stop_after)
        with open(log_path, "a", newline="") as fh:
            writer = csv.DictWriter(fh, LOG_FIELDS)
            while self.episode < last:
                row = self.run_episode()
                self.wall_s = time.perf_counter() - t0
                row["wall_s"] = round(self.wall_s, 3)
                writer.writerow(row)
                bar.update(1)
                if self.episode % self.cfg.checkpoint_every == 0 or self.episode == self.cfg.n_episodes:
                    fh.flush()
                    self.save_checkpoint(ckpt)
        bar.close()
        if self.episode == self.cfg.n_episodes:
            torch.save(self.net.state_dict(), self.out / "model.pt")
        summary = {"episodes": self.episode, "env_steps": self.env_steps, "updates": self.updates,
                   "wall_s": round(self.wall_s, 2), "final_epsilon": self.epsilon}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path: Path) -> None:
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": self.cfg.to_dict(),
            "episode": self.episode, "updates": self.updates, "env_steps": self.env_steps,
            "epsilon": self.epsilon, "wall_s": self.wall_s,
            "model": self.net.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.opt.state_dict(),
            "memory": self.memory.state_dict(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "sampler": self.sampler.state_dict(),
        }
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)  # never leave a half-written checkpoint behind

    def load_checkpoint(self, path: Path) -> None:
        state = load_torch_file(path)
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not an hsp-kit training checkpoint")
        saved = DQNConfig.from_dict(state["config"], source=str(path))
        if saved != self.cfg:
            diff = {k: (v, getattr(self.cfg, k)) for k, v in saved.to_dict().items() if self.cfg.to_dict()[k] != v}
            raise ValueError(f"{path}: checkpoint was made with a different config {diff} (checkpoint, now); "
                             "delete it or use another folder")
        self.net.load_state_dict(state["model"])
        if self.target is not self.net:
            self.target.load_state_dict(state["target"])
        self.opt.load_state_dict(state["optimizer"])
        self.memory.load_state_dict(state["memory"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.sampler.load_state_dict(state["sampler"])
        self.episode, self.updates, self.env_steps = int(state["episode"]), int(state["updates"]), int(state["env_steps"])
        self.epsilon, self.wall_s = float(state["epsilon"]), float(state["wall_s"])


def _truncate_log(path: Path, episodes: int) -> None:
    """Keep the header and the first ``episodes`` rows (rows after the checkpoint are redone)."""
    lines = path.read_text().splitlines(keepends=True) if path.exists() else []
    if not lines:
        lines = [",".join(LOG_FIELDS) + "\n"]
    path.write_text("".join(lines[: 1 + episodes]))


def load_torch_file(path: str | Path) -> Any:
    """``torch.load(weights_only=True)`` with a clear error naming the file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, foreign pickle, random bytes...
        raise ValueError(f"{path}: not a readable torch checkpoint (truncated or foreign file?): "
                         f"{type(exc).__name__}") from None


def load_model(run_dir: str | Path, size: int | None = None) -> tuple[QNetwork, DQNConfig]:
    """The trained Q-network of a run folder (``model.pt`` + ``config.json``), checked before use."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    try:
        cfg = DQNConfig.from_dict(json.loads(cfg_path.read_text()), source=str(cfg_path))
    except FileNotFoundError:
        raise FileNotFoundError(f"{cfg_path}: missing (a run folder holds config.json and model.pt)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{cfg_path}: not valid JSON ({exc.msg})") from None
    if size is not None and cfg.size != size:
        raise ValueError(f"{run_dir}: model was trained on the {cfg.size}x{cfg.size} grid, not {size}x{size}")
    state = load_torch_file(run_dir / "model.pt")
    net = QNetwork(cfg.size, cfg.hidden)
    expected = net.state_dict()
    if not isinstance(state, dict) or set(state) != set(expected):
        raise ValueError(f"{run_dir / 'model.pt'}: not a Q-network state_dict (keys {sorted(state)[:4]}...)"
                         if isinstance(state, dict) else f"{run_dir / 'model.pt'}: not a state_dict")
    for k, v in state.items():
        if tuple(v.shape) != tuple(expected[k].shape):
            n_in = state["net.0.weight"].shape[1] if "net.0.weight" in state else "?"
            raise ValueError(f"{run_dir / 'model.pt'}: tensor {k} has shape {tuple(v.shape)}, expected "
                             f"{tuple(expected[k].shape)}: the weights (input {n_in}) do not fit the "
                             f"{cfg.size}x{cfg.size} network of config.json")
    net.load_state_dict(state)
    net.eval()
    return net, cfg


def train_population(configs: list[DQNConfig], out_dirs: list[str | Path], progress: bool = True,
                     device: str = "cpu") -> list[dict]:
    """Train a population of runs (one folder each), resuming any that has a checkpoint; their summaries.

    The unit of work of a sweep. (Sequential for now; the batched population trainer replaces the body.)
    """
    if len(configs) != len(out_dirs):
        raise ValueError(f"train_population: {len(configs)} configs but {len(out_dirs)} folders")
    if device != "cpu":
        raise ValueError(f"train_population: device {device!r} not supported yet")
    return [Trainer(c, d).train(progress=progress) for c, d in zip(configs, out_dirs)]
