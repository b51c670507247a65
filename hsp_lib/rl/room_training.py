"""The trainer for a room: the population trainer on the empty rooms, the observation-replay trainer on
the rooms with obstacles.

In an obstacle room the observation is not a function of the agent's cell (the balls move, the crossing
walls change with every episode's layout), so :class:`RoomTrainer` stores whole observations in its replay
memory and computes the first layer densely. One run per trainer; one episode after another in the numpy
twin of the room (:class:`~hsp_lib.rl.roomgrid.BatchedRoomGrid`, proved equal to minigrid), every
episode under its own reset seed: in a dynamic room the balls' seed, drawn below
:data:`~hsp_lib.rl.rooms.EVAL_SEED_BASE` (so never an evaluation seed), in a crossing room a training
layout from :class:`~hsp_lib.rl.rooms.TrainingLayouts` (never a held-out one). The start comes from the
algorithm's room sampler (:func:`~hsp_lib.rl.samplers.make_room_sampler`), given the episode's layout.

The DQN step is the empty-room trainer's, written for a dense network: the target
``r + gamma max_a Q'(s2, a) (1 - done)`` (``Q'`` the target network, or the online one without), the
gradient ``scale * (q - y)`` of :data:`~hsp_lib.rl.training.LOSS_SCALE` on the chosen action, and
RMSprop. Without a target network (the study's readings) it is computed as the empty room's fused
arithmetic computes it (one forward pass over ``[s; s2]``, the gradient by hand, RMSprop in one pass per
tensor; in the rooms of :data:`~hsp_lib.rl.room_first_layer.SPARSE_FIRST_LAYER_ROOMS` the first layer from
the few entries each observation changes in the empty room); with one, or with ``RoomTrainer(..., reference=True)``, by the readable reference (autograd and
``torch.optim.RMSprop``, what :meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop_reference` computes op for
op): the same numbers up to rounding. Epsilon-greedy, the update condition, epsilon decay and resets follow the empty-room trainer, drawn
from the run's one numpy generator in the same order (reset seed, start, then per step the exploration
draw and the minibatch). The network is Table 5's MLP on the room's input size, initialised as
:func:`~hsp_lib.rl.popnet.initial_state` initialises the empty room's.

Run folder (:mod:`hsp_lib.rl.rundir`): ``config.json`` (:class:`~hsp_lib.rl.room_config.RoomConfig`),
``log.csv`` (one row per episode, with the reset seed and whether it ended in a collision),
``checkpoint.pt`` (network, target, optimiser, replay memory, generator, sampler, counters) and, when
finished, ``model.pt``, ``log.csv.gz``, ``evaluation.csv.gz`` (the greedy evaluation, one row per
episode: start, seed, outcome, steps, the static optimum) and ``summary.json``. A run resumed from a
checkpoint writes the same log (but the wall-time column) and the same weights as an uninterrupted one.
"""
from __future__ import annotations

import copy
import csv
import gzip
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from torch import nn

from ..kit.interrupts import Interrupted
from ..kit.machine import code_commit, machine_record, torch_settings
from . import rmsprop_kernel, rooms, rundir
from .agent import mlp
from .distance_curriculum import default_schedule
from .popnet import clamp_is_exact, rmsprop_dense_
from .room_config import RoomConfig
from .room_evaluation import OUTCOMES, RoomEvaluation, evaluate_crossing, evaluate_dynamic
from .room_first_layer import SPARSE_FIRST_LAYER_ROOMS, base_observation, first_layer, first_layer_step_
from .roomgrid import BatchedRoomGrid
from .runfiles import load_torch_file
from .samplers import make_room_sampler
from .training import LOG_FLUSH_S, LOSS_SCALE, PopulationTrainer, seed_everything

ROOM_LOG_FIELDS = ["episode", "level", "start_x", "start_y", "start_dir", "reset_seed", "steps", "reward",
                   "success", "collision", "epsilon", "mean_loss", "wall_s"]
ROOM_CHECKPOINT_FORMAT = "hsp-kit-room-checkpoint-v1"
EVAL_COLUMNS = ["x", "y", "dir", "seed", "outcome", "steps", "optimal"]


def make_trainer(room: str | rooms.RoomSpec, configs: list, out_dirs: list, device: str = "cpu"):
    """The trainer of ``configs`` in ``room``: a :class:`~hsp_lib.rl.training.PopulationTrainer` on an
    empty room (each config's ``size`` the room's), a :class:`RoomTrainer` on a room with obstacles (one
    :class:`~hsp_lib.rl.room_config.RoomConfig` of that room)."""
    spec = rooms.get_room(room)
    if spec.kind != "empty":
        if len(configs) != 1 or len(out_dirs) != 1:
            raise ValueError(f"room {spec.name!r}: the room trainer trains one run ({len(configs)} configs given)")
        cfg = configs[0]
        if not isinstance(cfg, RoomConfig) or cfg.room != spec.name:
            raise ValueError(f"room {spec.name!r}: needs a RoomConfig with room={spec.name!r}, got "
                             f"{type(cfg).__name__}{f' of room {cfg.room!r}' if isinstance(cfg, RoomConfig) else ''}")
        return RoomTrainer(cfg, out_dirs[0], device=device)
    for cfg in configs:
        if isinstance(cfg, RoomConfig):
            raise ValueError(f"room {spec.name!r} is empty: train DQNConfig runs there, not a RoomConfig of {cfg.room!r}")
        if cfg.size != spec.size:
            raise ValueError(f"DQNConfig field 'size' = {cfg.size} does not fit room {spec.name!r} ({spec.size}x{spec.size})")
    return PopulationTrainer(configs, out_dirs, device=device)


class RoomQNetwork(nn.Module):
    """Table 5's MLP on a room's observation (the state_dict keys of :class:`~hsp_lib.rl.agent.QNetwork`)."""

    def __init__(self, n_inputs: int, hidden: tuple[int, ...] = (512, 256, 64)):
        super().__init__()
        self.net = mlp([int(n_inputs), *hidden, 3])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float())


def room_network(n_inputs: int, hidden: tuple[int, ...], seed: int, init: str = "torch") -> RoomQNetwork:
    """The initial network of a run: ``torch.manual_seed(seed)`` then :class:`RoomQNetwork` (torch's
    ``nn.Linear`` init), or for ``"keras"`` Glorot-uniform weights and zero biases drawn after it, layer by
    layer, as :func:`~hsp_lib.rl.popnet.initial_state` does for the empty room."""
    torch.manual_seed(seed)
    net = RoomQNetwork(n_inputs, hidden)
    if init == "keras":
        for layer in net.net:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight)
                nn.init.zeros_(layer.bias)
    elif init != "torch":
        raise ValueError(f"init {init!r}: must be 'torch' or 'keras'")
    return net


class ObservationMemory:
    """A ring buffer of ``(obs, a, r, obs2, done)`` with whole observations (uint8)."""

    def __init__(self, capacity: int, n_inputs: int):
        self.capacity = int(capacity)
        self.s = np.zeros((capacity, n_inputs), np.uint8)
        self.s2 = np.zeros((capacity, n_inputs), np.uint8)
        self.a = np.zeros(capacity, np.int64)
        self.r = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.pos, self.full = 0, False

    def __len__(self) -> int:
        return self.capacity if self.full else self.pos

    def push(self, s: np.ndarray, a: int, r: float, s2: np.ndarray, done: bool) -> None:
        i = self.pos
        self.s[i], self.a[i], self.r[i], self.s2[i], self.done[i] = s, a, r, s2, float(done)
        self.pos = (i + 1) % self.capacity
        self.full |= self.pos == 0

    def state(self) -> dict[str, Any]:
        return {k: torch.from_numpy(getattr(self, k).copy()) for k in ("s", "a", "r", "s2", "done")} | {
            "pos": self.pos, "full": self.full}

    def load(self, d: dict[str, Any], where: str) -> None:
        if tuple(d["s"].shape) != self.s.shape:
            raise ValueError(f"{where}: replay memory of shape {tuple(d['s'].shape)} does not fit {self.s.shape}")
        for k in ("s", "a", "r", "s2", "done"):
            getattr(self, k)[:] = d[k].numpy()
        self.pos, self.full = int(d["pos"]), bool(d["full"])


def _epsilon_reset_due(cfg: RoomConfig, episode: int, opened: bool) -> bool:
    """As :func:`hsp_lib.rl.training.epsilon_reset_due`, with the room's distance schedule for ``"schedule"``."""
    if cfg.eps_resets == "levels":
        return opened
    if cfg.eps_resets == "schedule":
        return episode in {lv.start_episode for lv in default_schedule(cfg.room)[1:]}
    return False


class RoomTrainer:
    """DQN with a start curriculum in one room with obstacles (see the module docstring)."""

    def __init__(self, cfg: RoomConfig, out_dir: str | Path, device: str = "cpu", reference: bool = False):
        if not isinstance(cfg, RoomConfig):
            raise ValueError(f"RoomTrainer: needs a RoomConfig, got {type(cfg).__name__}")
        if device != "cpu":
            raise ValueError(f"RoomTrainer: device {device!r}: the room trainer runs on the CPU only")
        self.cfg, self.out = cfg, Path(out_dir)
        self.spec = rooms.get_room(cfg.room)
        self.n_inputs = rooms.obs_size(self.spec)
        self.rng = seed_everything(cfg.seed)
        self.net = room_network(self.n_inputs, cfg.hidden, cfg.seed, cfg.init)
        self.target = copy.deepcopy(self.net) if cfg.target_update else None
        self.opt = torch.optim.RMSprop(self.net.parameters(), lr=cfg.lr, alpha=cfg.rms_rho, eps=cfg.rms_eps,
                                       foreach=False)
        self.sampler = make_room_sampler(cfg.room, cfg.algorithm, cfg.gate_threshold, cfg.gate_window)
        self.layouts = rooms.TrainingLayouts(self.spec) if self.spec.kind == "crossing" else None
        self.memory = ObservationMemory(cfg.memory, self.n_inputs)
        self.scale = LOSS_SCALE[cfg.loss_reduction](cfg.batch_size)
        self.ready = max(cfg.learning_starts, cfg.batch_size)
        self.epsilon = cfg.eps_start
        self.episode = self.updates = self.env_steps = 0
        self.wall_s = 0.0
        self.semantics: str = rundir.ROOM_TRAINING_SEMANTICS
        self.machines: list[dict] = []
        self.layers = [layer for layer in self.net.net if isinstance(layer, nn.Linear)]
        self.base = base_observation(self.spec)
        """The empty room's observation (float32): the first layer's fused step starts from it."""
        self.fast = not reference and self.target is None and clamp_is_exact(cfg.rms_eps)
        """Whether :meth:`update` takes the fused step (:meth:`_fused_step`) or the readable reference."""
        self.sparse = self.fast and self.spec.name in SPARSE_FIRST_LAYER_ROOMS
        """Whether the fused step computes the first layer from the entries each observation changes in the
        empty room (:mod:`~hsp_lib.rl.room_first_layer`) rather than as a dense product."""
        self._hold_first_layer_transposed()
        self._weights = [layer.weight for layer in self.layers]
        self._biases = [layer.bias for layer in self.layers]

    def _hold_first_layer_transposed(self) -> None:
        """For the sparse first layer, store the first layer's weight and its square average transposed in memory, (in,
        out) row by row, so that an input's column of weights is one contiguous row: the same values, the same
        ``(out, in)`` tensors and state_dict for every reader (their strides alone differ)."""
        if not self.sparse:
            return
        w = self.layers[0].weight
        if not w.t().is_contiguous():
            w.data = w.data.t().contiguous().t()
        st = self.opt.state.get(w, {})
        if "square_avg" in st and not st["square_avg"].t().is_contiguous():
            st["square_avg"] = st["square_avg"].t().contiguous().t()

    # ------------------------------------------------------------------ one update
    def update(self) -> float:
        """One update on a minibatch drawn from the memory; its loss (as the log reports it)."""
        cfg = self.cfg
        idx = self.rng.integers(0, len(self.memory), cfg.batch_size)
        m = self.memory
        both = torch.from_numpy(np.concatenate([m.s[idx], m.s2[idx]])).float()  # [s; s2], one conversion
        a, r, done = torch.from_numpy(m.a[idx]), torch.from_numpy(m.r[idx]), torch.from_numpy(m.done[idx])
        err = (self._fused_step(both, a, r, done) if self.fast
               else self._reference_step(both[: cfg.batch_size], a, r, both[cfg.batch_size:], done))
        self.updates += 1
        if self.target is not None and self.updates % cfg.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        sq = float((err * err).sum())
        return sq / (cfg.batch_size if cfg.loss_reduction == "mean" else 1) / (3 if cfg.loss_reduction == "keras_batched" else 1)

    def _reference_step(self, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor, s2: torch.Tensor,
                        done: torch.Tensor) -> torch.Tensor:
        """The readable step: the target from ``Q'`` (the target network, or the online one), autograd's
        gradient of ``scale * (q - y)`` on the chosen action, ``torch.optim.RMSprop``. Returns ``q - y``."""
        cfg = self.cfg
        with torch.no_grad():
            q_next = (self.target or self.net)(s2).max(1).values
            y = r + cfg.gamma * q_next * (1 - done)
        q = self.net(s).gather(1, a.unsqueeze(1)).squeeze(1)
        err = q.detach() - y
        self.opt.zero_grad(set_to_none=False)
        q.backward(self.scale * err)
        self.opt.step()
        return err

    def _fused_step(self, both: torch.Tensor, a: torch.Tensor, r: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """:meth:`_reference_step` without a target network, computed as the empty room's fused arithmetic
        computes it: ``Q(s)`` and ``Q(s2)`` in one forward pass over ``[s; s2]`` (with :attr:`sparse`, the first
        layer and its weight gradient from the entries each observation changes in the empty room,
        :mod:`~hsp_lib.rl.room_first_layer`; its RMSprop step then in the pass that computes its gradient,
        :func:`~hsp_lib.rl.room_first_layer.first_layer_step_`), the gradient by hand (no autograd), and RMSprop
        in one pass over each tensor (:func:`~hsp_lib.rl.popnet.rmsprop_dense_`, the root correctly rounded)
        on the optimiser's own square averages, so that checkpoints keep their format. ``both``: ``[s; s2]``
        (2B, D). The same numbers up to rounding (``tests/test_obstacles.py`` compares the two). The whole step
        is one call of the kernel's ``room_step_`` where it is built and the tensors suit it (the ATen calls of
        :meth:`_fused_step_torch` in their order: the same bits, without Python between them), else
        :meth:`_fused_step_torch`. Returns ``q - y``."""
        cfg, layers = self.cfg, self.layers
        params = [p for layer in layers for p in (layer.weight, layer.bias)]
        squares, steps = [], []
        for p in params:
            st = self.opt.state[p]
            if not st:  # what torch.optim.RMSprop's first step creates
                st["step"], st["square_avg"] = torch.tensor(0.0), torch.zeros_like(p, memory_format=torch.preserve_format)
            steps.append(st["step"])
            squares.append(st["square_avg"])
        kernel = rmsprop_kernel.kernel()
        if kernel is not None and hasattr(kernel, "room_step_"):  # the step counts too
            err = kernel.room_step_(params[0::2], params[1::2], squares[0::2], squares[1::2], steps, both, a, r,
                                    done, self.base, cfg.gamma, self.scale, cfg.lr, cfg.rms_rho, cfg.rms_eps, self.sparse)
            if err is not None:
                return err
        torch._foreach_add_(steps, 1.0)
        return self._fused_step_torch(both, a, r, done, squares, kernel)

    def _fused_step_torch(self, both: torch.Tensor, a: torch.Tensor, r: torch.Tensor, done: torch.Tensor,
                          squares: list[torch.Tensor], kernel: Any | None) -> torch.Tensor:
        """:meth:`_fused_step` in torch operations from Python (each layer's weight then bias in ``squares``,
        their square averages). Returns ``q - y``."""
        cfg, layers, bsz = self.cfg, self.layers, both.shape[0] // 2
        with torch.no_grad():
            h, hs, zs = both, [], []
            for i, layer in enumerate(layers):
                hs.append(h)
                if i == 0 and self.sparse:  # the empty room's layer plus the entries the observation changes
                    zb = torch.addmv(layer.bias, layer.weight, self.base)
                    z = first_layer(zb, layer.weight.t(), h, self.base, kernel)
                else:
                    z = torch.addmm(layer.bias, h, layer.weight.t())
                if i < len(layers) - 1:
                    zs.append(z)
                    h = torch.relu(z)
            y = r + cfg.gamma * z[bsz:].max(1).values * (1 - done)
            err = z[:bsz].gather(1, a.unsqueeze(1)).squeeze(1) - y
            g = torch.zeros(bsz, z.shape[1]).scatter_(1, a.unsqueeze(1), (self.scale * err).unsqueeze(1))
            grads: list[torch.Tensor] = []
            for i in range(len(layers) - 1, -1, -1):
                gsum = g.sum(0)
                if i or not self.sparse:
                    gw = g.t().mm(hs[i][:bsz])
                else:  # stepped below from g itself (first_layer_step_): no gradient tensor
                    gw = torch.empty(0)
                grads[:0] = [gw, gsum]
                if i:
                    g = torch.ops.aten.threshold_backward(g.mm(layers[i].weight), zs[i - 1][:bsz], 0)
            params = [p for layer in layers for p in (layer.weight, layer.bias)]
            if self.sparse:  # the first layer (in, out), as its weight is held: views, stepped in place
                first_layer_step_(params[0].t(), squares[0].t(), self.base, grads[1], g, hs[0][:bsz], cfg.lr,
                                  cfg.rms_rho, cfg.rms_eps, kernel)
                params, squares, grads = params[1:], squares[1:], grads[1:]
            rmsprop_dense_(params, squares, grads, cfg.lr, cfg.rms_rho, cfg.rms_eps, kernel)
        return err

    # ------------------------------------------------------------------ one episode
    def act(self, obs: np.ndarray) -> int:
        """The greedy action of observation ``obs`` (the network's argmax): one call of the kernel's ``room_act_``
        where it is built and the tensors suit it (the forward pass's ATen calls: the same action), else the
        network's forward pass from Python."""
        x = torch.from_numpy(obs[None]).float()
        kernel = rmsprop_kernel.kernel()
        if kernel is not None and hasattr(kernel, "room_act_"):
            action = kernel.room_act_(self._weights, self._biases, x)
            if action >= 0:
                return int(action)
        with torch.no_grad():
            return int(self.net(x)[0].argmax())

    def run_episode(self, env: BatchedRoomGrid, t0: float) -> dict[str, Any]:
        cfg, rng, ep = self.cfg, self.rng, self.episode + 1
        if self.layouts is not None:
            seed, lay = self.layouts.draw(rng)
        else:
            seed, lay = int(rng.integers(rooms.EVAL_SEED_BASE)), None
        start, level, opened = self.sampler.start(ep, rng, lay)
        if _epsilon_reset_due(cfg, ep, opened):
            self.epsilon = max(self.epsilon, cfg.eps_level)
        eps_used, ret, losses = self.epsilon, 0.0, []
        obs = env.reset(np.asarray(start, np.int64)[None], [seed])[0]
        term = trunc = False
        r = 0.0
        while not (term or trunc):
            if rng.random() < self.epsilon:
                action = int(rng.integers(3))
            else:
                action = self.act(obs)
            obs2_b, r_b, term_b, trunc_b = env.step(np.array([action]))
            obs2, r, term, trunc = obs2_b[0], float(r_b[0]), bool(term_b[0]), bool(trunc_b[0])
            self.memory.push(obs, action, r, obs2, term or (trunc and not cfg.bootstrap_timeout))
            self.env_steps += 1
            ret += r
            last = term or trunc
            if (len(self.memory) >= self.ready and self.env_steps % cfg.train_every == 0
                    and (cfg.update_on_last_step or not last)):
                losses.append(self.update())
                if cfg.eps_decay_per == "update":
                    self.epsilon = max(cfg.eps_min, self.epsilon * cfg.eps_decay)
            obs = obs2
        success = term and r > 0
        self.sampler.record(success)
        self.episode = ep
        if cfg.eps_decay_per == "episode":
            self.epsilon = max(cfg.eps_min, self.epsilon * cfg.eps_decay)
        self.wall_s = time.perf_counter() - t0
        return {"episode": ep, "level": level + 1, "start_x": int(start[0]), "start_y": int(start[1]),
                "start_dir": int(start[2]), "reset_seed": seed, "steps": int(env.steps[0]), "reward": round(ret, 6),
                "success": int(success), "collision": int(term and r < 0), "epsilon": round(eps_used, 6),
                "mean_loss": round(float(np.mean(losses)), 8) if losses else "", "wall_s": round(self.wall_s, 3)}

    # ------------------------------------------------------------------ the run
    def train(self, resume: bool = True, progress: bool = False, stop_after: int | None = None,
              stop: Any = None) -> dict[str, Any]:
        """Train to ``n_episodes`` (or ``stop_after`` more episodes), resuming from ``checkpoint.pt``; at the
        end evaluate greedily and write the finished files. ``stop`` (anything with ``is_set()``): end the
        episode under way, save the checkpoint, raise :class:`~hsp_lib.kit.interrupts.Interrupted`."""
        with torch_settings(threads=1, flush_denormal=True):
            return self._train(resume, progress, stop_after, stop)

    def _train(self, resume: bool, progress: bool, stop_after: int | None, stop: Any) -> dict[str, Any]:
        from tqdm.auto import tqdm

        cfg, out = self.cfg, self.out
        out.mkdir(parents=True, exist_ok=True)
        here, commit = machine_record(), code_commit()
        (out / "config.json").write_text(cfg.to_json() + "\n")
        ckpt, log_path = out / "checkpoint.pt", out / "log.csv"
        if resume and ckpt.exists():
            self.load_checkpoint(ckpt)
            lines = log_path.read_text().splitlines(keepends=True) if log_path.exists() else []
            log_path.write_text("".join((lines or [",".join(ROOM_LOG_FIELDS) + "\n"])[: 1 + self.episode]))
        else:
            with open(log_path, "w", newline="") as fh:
                csv.DictWriter(fh, ROOM_LOG_FIELDS).writeheader()
        if here not in self.machines:
            self.machines.append(here)
        last = cfg.n_episodes if stop_after is None else min(cfg.n_episodes, self.episode + stop_after)
        env = BatchedRoomGrid(self.spec, 1, cfg.max_steps)
        t0 = time.perf_counter() - self.wall_s
        stopped, flushed = False, time.perf_counter()
        bar = tqdm(total=cfg.n_episodes, initial=self.episode, disable=not progress, mininterval=2,
                   desc=f"{cfg.algorithm} {cfg.room} seed {cfg.seed}")
        with open(log_path, "a", newline="") as fh:
            log = csv.DictWriter(fh, ROOM_LOG_FIELDS)
            while self.episode < last:
                log.writerow(self.run_episode(env, t0))
                bar.update(1)
                if self.episode % cfg.checkpoint_every == 0 or self.episode == cfg.n_episodes:
                    fh.flush()
                    self.save_checkpoint(ckpt)
                elif time.perf_counter() - flushed > LOG_FLUSH_S:
                    fh.flush()
                    flushed = time.perf_counter()
                if stop is not None and stop.is_set():
                    stopped = True
                    break
            fh.flush()
        bar.close()
        if stopped and self.episode < cfg.n_episodes:
            self.save_checkpoint(ckpt)
        summary: dict[str, Any] = {"episodes": self.episode, "env_steps": self.env_steps, "updates": self.updates,
                                   "wall_s": round(self.wall_s, 2), "final_epsilon": self.epsilon, "population": 1,
                                   "semantics": self.semantics, "trained_by": commit, "machine": here,
                                   "machines": self.machines}
        if self.episode == cfg.n_episodes:
            torch.save(self.net.state_dict(), out / "model.pt")
            with open(log_path, "rb") as src, gzip.GzipFile(out / "log.csv.gz", "wb", mtime=0) as dst:
                dst.write(src.read())
            t1 = time.perf_counter()
            ev = evaluate_network(self.net, cfg)
            write_evaluation(out / "evaluation.csv.gz", ev)
            summary["eval_wall_s"] = round(time.perf_counter() - t1, 2)
            summary["evaluation"] = {k: (None if v != v else round(v, 6)) for k, v in ev.rates().items()}
        rundir.write_json(out / "summary.json", summary)
        if stopped and self.episode < cfg.n_episodes:
            raise Interrupted(f"training stopped on request; checkpoint saved ({out} at episode {self.episode}): "
                              "train again to resume from there")
        return summary

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path: Path) -> None:
        state = {"format": ROOM_CHECKPOINT_FORMAT, "config": self.cfg.to_dict(), "episode": self.episode,
                 "updates": self.updates, "env_steps": self.env_steps, "epsilon": self.epsilon,
                 "wall_s": self.wall_s, "semantics": self.semantics, "machines": self.machines,
                 "model": self.net.state_dict(), "target": (self.target or self.net).state_dict(),
                 "optimizer": self.opt.state_dict(), "memory": self.memory.state(),
                 "rng": self.rng.bit_generator.state, "sampler": self.sampler.state_dict()}
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)

    def load_checkpoint(self, path: Path) -> None:
        state = load_torch_file(path)
        if not isinstance(state, dict) or state.get("format") != ROOM_CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not an hsp-kit room training checkpoint")
        rundir.check_config(RoomConfig.from_dict(state["config"], source=str(path)), self.cfg, path, "checkpoint")
        self.net.load_state_dict(state["model"])
        if self.target is not None:
            self.target.load_state_dict(state["target"])
        self.opt.load_state_dict(state["optimizer"])
        self._hold_first_layer_transposed()
        self.memory.load(state["memory"], str(path))
        self.rng.bit_generator.state = state["rng"]
        self.sampler.load_state_dict(state["sampler"])
        self.episode, self.updates, self.env_steps = int(state["episode"]), int(state["updates"]), int(state["env_steps"])
        self.epsilon, self.wall_s = float(state["epsilon"]), float(state["wall_s"])
        self.semantics = self.semantics if state.get("semantics") == self.semantics else "mixed"
        self.machines = [m for m in state.get("machines", []) if isinstance(m, dict)]


# ----------------------------------------------------------------------------- evaluation of a trained run
def evaluate_network(net: nn.Module, cfg: RoomConfig) -> RoomEvaluation:
    """The greedy policy of ``net`` from every start: under ``cfg.eval_obstacle_seeds`` fixed obstacle seeds
    (dynamic rooms) or on every held-out layout (crossing rooms), in the numpy twin."""
    def batched(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(np.asarray(obs)).float()).argmax(1).numpy()

    with torch_settings(threads=1, flush_denormal=True):
        if rooms.get_room(cfg.room).kind == "dynamic":
            return evaluate_dynamic(None, cfg.room, cfg.eval_obstacle_seeds, max_steps=cfg.max_steps,  # type: ignore[arg-type]
                                    batched_policy=batched)
        return evaluate_crossing(None, cfg.room, max_steps=cfg.max_steps, batched_policy=batched)  # type: ignore[arg-type]


def write_evaluation(path: Path, ev: RoomEvaluation) -> None:
    """One row per evaluation episode (``x, y, dir, seed, outcome, steps, optimal``), gzip-compressed."""
    df = pd.DataFrame(np.column_stack([ev.starts, ev.seeds, ev.outcome, ev.steps, ev.optimal]), columns=EVAL_COLUMNS)
    with gzip.GzipFile(path, "wb", mtime=0) as fh:
        fh.write(df.to_csv(index=False).encode())


def read_evaluation(run_dir: str | Path, cfg: RoomConfig) -> RoomEvaluation:
    """A finished run's ``evaluation.csv.gz`` as a :class:`~hsp_lib.rl.room_evaluation.RoomEvaluation`."""
    path = Path(run_dir) / "evaluation.csv.gz"
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise rundir.RunFolderError(f"{path}: missing (the run is not finished)") from None
    except (OSError, ValueError) as exc:
        raise rundir.RunFolderError(f"{path}: not a readable evaluation ({exc})") from None
    if list(df.columns) != EVAL_COLUMNS or df.empty or not df["outcome"].isin(range(len(OUTCOMES))).all():
        raise rundir.RunFolderError(f"{path}: expected columns {EVAL_COLUMNS} and outcomes 0-2")
    spec = rooms.get_room(cfg.room)
    a = df.to_numpy(np.int64)
    return RoomEvaluation(spec.name, spec.kind, a[:, :3], a[:, 3], a[:, 4], a[:, 5], a[:, 6])


def train_room_runs(configs: list[RoomConfig], out_dirs: list[str | Path], stop: Any = None,
                    progress: bool = False) -> list[dict[str, Any]]:
    """Train room runs one after another (each resumes from its checkpoint); their summaries."""
    return [RoomTrainer(c, d).train(progress=progress, stop=stop) for c, d in zip(configs, out_dirs)]
