"""Training DQN and HSP-DQN: one loop for both, read top to bottom.

A run lives in a folder: ``config.json`` (the :class:`~hsp_lib.rl.agent.DQNConfig`), ``log.csv`` (one
row per episode: episode, level, start, steps, reward, success, epsilon, mean loss, wall seconds),
``checkpoint.pt`` (everything needed to resume: networks, optimiser, replay memory, random generator
states, epsilon, curriculum) and, when finished, ``model.pt`` (the Q-network's ``state_dict``),
``qvalues.csv.gz`` (its Q-values of every start state: all a greedy evaluation needs, small enough to
commit for a study of hundreds of runs), ``log.csv.gz`` (the log, compressed) and ``summary.json``
(counts, wall time, the training semantics and arithmetic keys, the machine and the commit that trained it). The run
folder's name, state and config check belong to :mod:`hsp_lib.rl.rundir`.
A run killed mid-way resumes from its last checkpoint and produces the same log as an uninterrupted
one (apart from the wall-time column). The same seed on the same CPU under the same arithmetic gives
bit-identical logs; on another CPU, or under the other arithmetic (``arithmetic=``), the same semantics
(see :mod:`hsp_lib.rl.rundir`).
"""
from __future__ import annotations

import csv
import gzip
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..kit.interrupts import Interrupted
from ..kit.machine import code_commit, machine_record, torch_settings
from . import rundir
from .agent import DQNConfig, QNetwork
from .curriculum import PAPER_SCHEDULES, StartSampler
from .fastgrid import BatchedGrid
from .popnet import PopulationNet
from .replay import ReplayMemory
from .runfiles import load_model as load_model  # re-exported: the readers of a run import them from here
from .runfiles import load_torch_file, q_table, write_qvalues
from .runfiles import read_qvalues as read_qvalues
from .samplers import make_sampler

LOG_FIELDS = ["episode", "level", "start_x", "start_y", "start_dir", "steps", "reward", "success",
              "epsilon", "mean_loss", "wall_s"]
CHECKPOINT_FORMAT = "hsp-kit-checkpoint-v2"  # v2: one member of a population (v1: the single-run trainer)
OLD_CHECKPOINT_FORMATS = ("hsp-kit-checkpoint-v1",)
LOG_FLUSH_S = 1.0  # the longest a finished episode waits in the log's buffer (a sweep's progress reads the logs)
def _gzip_copy(src: Path, dst: Path) -> None:
    with open(src, "rb") as fh, gzip.GzipFile(dst, "wb", mtime=0) as out:
        out.write(fh.read())


def seed_everything(seed: int) -> np.random.Generator:
    """The one place a member is seeded: torch (network init) and the numpy generator (everything else)."""
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


@dataclass
class Member:
    """One agent of a population: its config, folder, random stream, sampler, counters and episode state."""

    cfg: DQNConfig
    out: Path
    rng: np.random.Generator
    sampler: StartSampler
    epsilon: float
    episode: int = 0  # episodes completed
    updates: int = 0
    env_steps: int = 0
    wall_s: float = 0.0
    semantics: str = ""  # training semantics it was trained under ("mixed" after resuming a checkpoint of other semantics)
    arithmetic: str = ""  # the update's arithmetic it was trained with ("mixed" after resuming one of another)
    machines: list[dict] = field(default_factory=list)  # every machine that trained part of it
    # the episode under way
    running: bool = False
    start: np.ndarray = field(default_factory=lambda: np.zeros(3, np.int64))
    level: int = 0
    eps_used: float = 0.0
    ret: float = 0.0
    losses: list[float] = field(default_factory=list)
    last: int = 0  # train up to this episode in this call
    log: Any = None  # the open log writer
    log_fh: Any = None


SHARED_FIELDS = ("size", "hidden", "lr", "rms_rho", "rms_eps", "rms_eps_in_sqrt")
"""DQNConfig fields every member of one population shares (tensor shapes, the fused optimiser step)."""


def population_key(cfg: DQNConfig) -> tuple:
    """Runs with the same key can train in one population. The literal Keras reading gets populations of its
    own: its 64 sequential single-sample steps per environment step would otherwise hold the others back."""
    return tuple(getattr(cfg, f) for f in SHARED_FIELDS) + (cfg.loss_reduction == "keras_per_sample",)


class PopulationTrainer:
    """DQN / HSP-DQN for N independent agents of one grid size, stepped in lockstep in one process.

    Each member has its own :class:`DQNConfig` (seed, algorithm, gamma, loss reading, target period,
    learning starts, epsilon schedule, ... may all differ; ``size`` and ``hidden`` are shared), its own
    folder (``config.json``, ``log.csv``, ``checkpoint.pt``, ``model.pt``, ``summary.json``), replay
    memory, random generator, sampler and epsilon. The network maths is batched over the population
    (:class:`~hsp_lib.rl.popnet.PopulationNet`), and a member's numbers do not depend on who else is in
    its population: trained alone (N = 1, the ordinary run) or among others, its log and weights are
    bit-identical (``tests/test_population.py``). A population of one is :class:`Trainer`.

    One tick: every member that is still training starts an episode if it has none, picks an
    epsilon-greedy action, the batched grid steps, the transitions go to the members' memories, and every
    member whose update is due does one (or, in the ``keras_per_sample`` reading, ``batch_size``
    single-sample updates), all in one batched computation.

    ``device``: ``"cpu"`` or a CUDA device (the whole population on that GPU). ``arithmetic``: how the
    update is computed (:data:`~hsp_lib.rl.rundir.ARITHMETICS`): today's fused one, or the readable
    reference that every run recording no arithmetic was computed with.
    """

    def __init__(self, configs: list[DQNConfig], out_dirs: list[str | Path], device: str = "cpu",
                 arithmetic: str = rundir.TRAINING_ARITHMETIC):
        if not configs:
            raise ValueError("PopulationTrainer: no configs (a population needs at least one member)")
        if len(configs) != len(out_dirs):
            raise ValueError(f"PopulationTrainer: {len(configs)} configs but {len(out_dirs)} folders")
        for name, why in zip(SHARED_FIELDS, ["tensor shapes"] * 2 + ["the fused optimiser step"] * 4):
            values = sorted({getattr(c, name) for c in configs})
            if len(values) > 1:
                raise ValueError(f"PopulationTrainer: members must share {name} ({why}), got {values}; "
                                 "train them in different populations")
        outs = [Path(d) for d in out_dirs]
        if len(set(outs)) != len(outs):
            raise ValueError("PopulationTrainer: two members share one folder")
        if device != "cpu" and not (device.startswith("cuda") and torch.cuda.is_available()):
            raise ValueError(f"PopulationTrainer: device {device!r} is not available (use 'cpu'"
                             f"{', or cuda' if torch.cuda.is_available() else '; no CUDA device here'})")
        if arithmetic not in rundir.ARITHMETICS:
            raise ValueError(f"PopulationTrainer: arithmetic {arithmetic!r} is not one of {', '.join(rundir.ARITHMETICS)}")
        self.device = torch.device(device)
        self.semantics = rundir.TRAINING_SEMANTICS
        self.arithmetic = arithmetic
        self.fused = arithmetic == rundir.TRAINING_ARITHMETIC
        self.one_call = True
        """Whether the fused step runs as one C++ call where it applies (:meth:`PopulationNet.dqn_step`: the same
        ops, so the same bits); False: op by op from Python (the readable fused step, for tests and benches)."""
        self.n = len(configs)
        c0 = configs[0]
        self.size, self.max_b = c0.size, max(c.batch_size for c in configs)
        self.net = PopulationNet(c0.size, c0.hidden, self.n, self.device)
        self.members: list[Member] = []
        for m, (cfg, out) in enumerate(zip(configs, outs)):
            out.mkdir(parents=True, exist_ok=True)
            rng = seed_everything(cfg.seed)
            self.net.init_member(m, cfg.seed, cfg.init)
            self.members.append(Member(cfg, out, rng, make_sampler(cfg.size, cfg.algorithm, cfg.gate_threshold, cfg.gate_window),
                                       cfg.eps_start))
        self.bootstrap_timeout = np.array([c.bootstrap_timeout for c in configs])
        self.periods = [c.target_update for c in configs]
        if any(self.periods):
            self.net.enable_targets()
        self.no_target = torch.tensor([p == 0 for p in self.periods], device=self.device)
        dev = self.device
        f32 = torch.float32
        self.lr, self.rho, self.eps, self.eps_in_sqrt = c0.lr, c0.rms_rho, c0.rms_eps, c0.rms_eps_in_sqrt
        self.gamma = torch.tensor([c.gamma for c in configs], dtype=f32, device=dev)
        # dL/dq = scale * (q - y): 'sum' 2, 'mean' 2/B, Keras mse over the 3 outputs 2/3 (one sample or summed)
        self.scale = torch.tensor([LOSS_SCALE[c.loss_reduction](c.batch_size) for c in configs], dtype=f32, device=dev)
        self.per_sample = [c.loss_reduction == "keras_per_sample" for c in configs]
        self.memory = ReplayMemory([c.memory for c in configs], dev)
        self.batch = [c.batch_size for c in configs]
        self.ready = [max(c.learning_starts, c.batch_size) for c in configs]  # memory length before updates begin
        self.env = BatchedGrid(self.size, self.n, max(c.max_steps for c in configs))
        self.env.done[:] = True
        self._rows = torch.arange(self.n, device=dev)

    def mem_len(self, m: int) -> int:
        """Transitions in member ``m``'s replay memory."""
        return self.memory.length(m)

    # ------------------------------------------------------------------ one gradient update of the due members
    def update(self, due: list[int], room: torch.Tensor | None = None) -> dict[int, float]:
        """One update for each member in ``due`` (the others stay exactly as they are); their losses.
        ``room``: the online network's :meth:`~hsp_lib.rl.popnet.PopulationNet.room` at its current
        weights, if already computed (the fused arithmetic's step uses it)."""
        idx = np.zeros((self.n, self.max_b), np.int64)
        for m in due:  # each member draws its minibatch from its own generator, as a lone run does
            b = self.batch[m]
            idx[m, :b] = self.members[m].rng.integers(0, self.memory.length(m), b)
        s, a, r, s2, done = self.memory.sample(idx)
        whole = len(due) == self.n and all(b == self.max_b for b in self.batch)
        keras = [m for m in due if self.per_sample[m]]
        exact_ones = whole and not keras  # a mask of ones multiplies nothing: leave it out
        if exact_ones:
            mask = None
        elif whole:
            mask = torch.ones((self.n, self.max_b), dtype=torch.float32, device=self.device)
        else:
            mask = torch.zeros((self.n, self.max_b), dtype=torch.float32, device=self.device)
            for m in due:
                mask[m, : self.batch[m]] = 1.0
        if len(keras) < len(due):
            batched = None if mask is None else mask * torch.tensor(
                [0.0 if p else 1.0 for p in self.per_sample], device=self.device).unsqueeze(1)
            losses = self._batched_step(s, a, r, s2, done, batched,
                                        [m for m in due if not self.per_sample[m]], room)
        else:
            losses = {}
        if keras:  # the sequential single-sample steps, on those members only
            whole = len(keras) == self.n
            sel = list(range(self.n)) if whole else keras
            net = self.net if whole else self.net.subset(sel)
            ix = torch.tensor(sel, device=self.device)
            assert mask is not None  # keras members are due, so the mask was made
            ks, ka, kr, ks2, kdone, kmask = (t.index_select(0, ix) for t in (s, a, r, s2, done, mask))
            kgamma, kno_target = (t.index_select(0, ix) for t in (self.gamma, self.no_target))
            got = self._per_sample_steps(net, ks, ka, kr, ks2, kdone, kmask, kgamma, kno_target,
                                         [sel.index(m) for m in keras])
            losses.update({sel[k]: v for k, v in got.items()})
            if not whole:
                self.net.write_back(sel, net)
        for m in due:
            self.members[m].updates += 1
        self._sync_targets(due)
        return losses

    def _sync_targets(self, due: list[int]) -> None:
        if self.net.tA is None:
            return
        sync = [m for m in due if self.periods[m] == 0 or self.members[m].updates % self.periods[m] == 0]
        if sync:  # period 0 (no target network) is the same as copying after every update
            mask = torch.zeros(self.n, dtype=torch.bool, device=self.device)
            mask[sync] = True
            self.net.sync_targets(mask)

    @staticmethod
    def _bootstrap(net: PopulationNet, s2: torch.Tensor, r: torch.Tensor, done: torch.Tensor, gamma: torch.Tensor,
                   no_target: torch.Tensor) -> torch.Tensor:
        """``r + gamma max_a Q'(s2, a) (1 - done)``: ``Q'`` the target network, or for a member without one
        (period 0) the online network as it is now."""
        with torch.no_grad():
            if net.tA is None:
                q_next = net.forward(s2).max(2).values
            elif not bool(no_target.any()):
                q_next = net.forward(s2, target=True).max(2).values
            else:
                q_next = torch.where(no_target.unsqueeze(1), net.forward(s2).max(2).values,
                                     net.forward(s2, target=True).max(2).values)
            return r + gamma.unsqueeze(1) * q_next * (1 - done)

    def _batched_step(self, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor, s2: torch.Tensor, done: torch.Tensor,
                      mask: torch.Tensor | None, due: list[int], room: torch.Tensor | None = None) -> dict[int, float]:
        """One update on the whole minibatch for the members ``due`` (the 'sum', 'mean' and 'keras_batched'
        readings; the others stay as they are). ``mask`` (N, B): 1 for the samples that count, None for all.

        Without target networks the fused arithmetic computes ``Q(s)`` and ``Q(s2)`` in one forward pass
        over ``[s; s2]`` (the same weights); the reference arithmetic in two, as written in
        :meth:`_bootstrap`."""
        due_set = set(due)
        frozen = [m for m in range(self.n) if m not in due_set]
        bsz = s.shape[1]
        sq_t = None
        if self.one_call and self.fused and mask is None and not frozen:  # all below, in one C++ call
            sq_t = self.net.dqn_step(s, a, r, s2, done, self.gamma, self.scale, self.lr, self.rho, self.eps, room,
                                     self.eps_in_sqrt)
        if sq_t is not None:
            return self._losses(sq_t.tolist(), due)
        if self.fused and self.net.tA is None:
            q_both, cache = self.net.forward(torch.cat([s, s2], 1), keep=True, room=room)
            q_all, cache = q_both[:, :bsz], self.net.head(cache, bsz)
            y = r + self.gamma.unsqueeze(1) * q_both[:, bsz:].max(2).values * (1 - done)
        else:
            y = self._bootstrap(self.net, s2, r, done, self.gamma, self.no_target)
            q_all, cache = self.net.forward(s, keep=True)
        q = q_all.gather(2, a.unsqueeze(2)).squeeze(2)
        err = q - y if mask is None else (q - y) * mask
        gq = torch.zeros_like(q_all).scatter_(2, a.unsqueeze(2), (self.scale.unsqueeze(1) * err).unsqueeze(2))
        step = self.net.rmsprop if self.fused else self.net.rmsprop_reference
        step(self.net.backward(gq, cache, self.fused), self.lr, self.rho, self.eps, frozen, self.eps_in_sqrt)
        return self._losses((err * err).sum(1).tolist(), due)

    def _losses(self, sq: list[float], due: list[int]) -> dict[int, float]:
        """Each due member's loss from its squared errors' sum, in its config's reduction."""
        out = {}
        for m in due:
            c = self.members[m].cfg
            out[m] = sq[m] / (c.batch_size if c.loss_reduction == "mean" else 1) / (3 if c.loss_reduction == "keras_batched" else 1)
        return out

    def _per_sample_steps(self, net: PopulationNet, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor,
                          s2: torch.Tensor, done: torch.Tensor, mask: torch.Tensor, gamma: torch.Tensor,
                          no_target: torch.Tensor, due: list[int]) -> dict[int, float]:
        """The literal Keras template: ``batch_size`` single-sample fits in sequence, each target taken from
        the network as it is at that moment, Keras' ``mse`` over the 3 outputs (the other two copied from
        the prediction, so the loss is the chosen action's squared error / 3)."""
        total = torch.zeros(s.shape[0], device=self.device)
        for j in range(s.shape[1]):
            mj = mask[:, j : j + 1]
            learn = mj[:, 0] > 0
            if not bool(learn.any()):
                continue
            frozen = [k for k in range(s.shape[0]) if not bool(learn[k])]
            sj, aj, s2j = s[:, j : j + 1], a[:, j : j + 1], s2[:, j : j + 1]
            y = self._bootstrap(net, s2j, r[:, j : j + 1], done[:, j : j + 1], gamma, no_target)
            q_all, cache = net.forward(sj, keep=True)
            q = q_all.gather(2, aj.unsqueeze(2)).squeeze(2)
            err = (q - y) * mj
            gq = torch.zeros_like(q_all).scatter_(2, aj.unsqueeze(2), ((2.0 / 3.0) * err).unsqueeze(2))
            step = net.rmsprop if self.fused else net.rmsprop_reference
            step(net.backward(gq, cache, self.fused), self.lr, self.rho, self.eps, frozen, self.eps_in_sqrt)
            total += (err * err).squeeze(1) / 3
        return {k: float(total[k]) / int(mask[k].sum()) for k in due}

    # ------------------------------------------------------------------ one tick of the population
    def _begin_episode(self, m: int) -> None:
        mb, cfg = self.members[m], self.members[m].cfg
        start, level, opened = mb.sampler.start(mb.episode + 1, mb.rng)
        if epsilon_reset_due(cfg, mb.episode + 1, opened):
            mb.epsilon = max(mb.epsilon, cfg.eps_level)  # re-explore (the newly opened ring, for HSP)
        mb.running, mb.start, mb.level, mb.eps_used = True, start, level, mb.epsilon
        mb.ret, mb.losses = 0.0, []
        env = self.env
        env.x[m], env.y[m], env.d[m] = start
        env.steps[m], env.done[m] = 0, False

    def _end_episode(self, m: int, success: bool, t0: float) -> None:
        mb, cfg = self.members[m], self.members[m].cfg
        mb.sampler.record(success)
        mb.episode += 1
        mb.running = False
        row = {"episode": mb.episode, "level": mb.level + 1, "start_x": int(mb.start[0]), "start_y": int(mb.start[1]),
               "start_dir": int(mb.start[2]), "steps": int(self.env.steps[m]), "reward": round(mb.ret, 6),
               "success": int(success), "epsilon": round(mb.eps_used, 6),
               "mean_loss": round(float(np.mean(mb.losses)), 8) if mb.losses else ""}
        if cfg.eps_decay_per == "episode":
            mb.epsilon = max(cfg.eps_min, mb.epsilon * cfg.eps_decay)
        mb.wall_s = time.perf_counter() - t0
        row["wall_s"] = round(mb.wall_s, 3)
        mb.log.writerow(row)
        if mb.episode % cfg.checkpoint_every == 0 or mb.episode == cfg.n_episodes:
            mb.log_fh.flush()
            self.save_checkpoint(m)

    def tick(self, active: list[int], t0: float) -> None:
        env, n = self.env, self.n
        for m in active:
            if not self.members[m].running:
                self._begin_episode(m)
        s = env.states
        actions = np.zeros(n, np.int64)
        greedy_needed = []
        for m in active:  # epsilon-greedy, each member from its own generator
            mb = self.members[m]
            if mb.rng.random() < mb.epsilon:
                actions[m] = int(mb.rng.integers(3))
            else:
                greedy_needed.append(m)
        room = None  # the first layer's room term at the current weights, shared with this tick's update
        if greedy_needed:
            with torch.no_grad():
                states = torch.from_numpy(s).to(self.device).unsqueeze(1)
                both = self.net.q_values(states) if self.one_call else None
                if both is None:
                    room = self.net.room(self.net.A, self.net.b[0])
                    q = self.net.forward(states, room=room)
                else:
                    room, q = both
                best = q[:, 0].argmax(1).cpu().numpy()
            for m in greedy_needed:
                actions[m] = best[m]
        _, r, term, trunc = env.step(actions, observe=False)
        s2 = env.states
        done = term | (trunc & ~self.bootstrap_timeout)
        self.memory.push(active, s, actions, r, s2, done)
        due = []
        for m in active:
            mb = self.members[m]
            mb.env_steps += 1
            mb.ret += float(r[m])
            last = bool(term[m]) or bool(trunc[m])  # the template's loop breaks on done before replay()
            if (self.memory.length(m) >= self.ready[m] and mb.env_steps % mb.cfg.train_every == 0
                    and (mb.cfg.update_on_last_step or not last)):
                due.append(m)
        if due:
            for m, loss in self.update(due, room).items():
                mb, cfg = self.members[m], self.members[m].cfg
                mb.losses.append(loss)
                if cfg.eps_decay_per == "update":  # the Keras template's replay(): decay after every update
                    mb.epsilon = max(cfg.eps_min, mb.epsilon * cfg.eps_decay)
        for m in active:
            if term[m] or trunc[m]:
                self._end_episode(m, bool(term[m]), t0)

    # ------------------------------------------------------------------ the run
    def train(self, resume: bool = True, progress: bool = True, position: int = 0,
              stop_after: int | None = None, stop: Any = None) -> list[dict[str, Any]]:
        """Train every member to its ``n_episodes`` (or ``stop_after`` more episodes, for tests of resuming).

        ``stop``: anything with ``is_set()`` (a :class:`threading.Event`, set by
        :func:`hsp_lib.kit.interrupts.stop_on_signals` for Ctrl-C); once it is set, every member ends the
        episode under way, its checkpoint is saved there and :class:`~hsp_lib.kit.interrupts.Interrupted`
        is raised, so that a resume continues from that episode with the log an uninterrupted run writes.
        The log is flushed at least every :data:`LOG_FLUSH_S` seconds, so it shows the episodes done.

        torch runs on one thread (measured faster than two for this MLP) with denormals flushed to zero
        (RMSprop averages of never-used weights decay into slow denormals) while it trains; both settings
        are restored afterwards. The training loop runs under ``torch.inference_mode`` (the maths is written
        out, nothing needs autograd, and each torch call dispatches faster)."""
        with torch_settings(threads=1, flush_denormal=True):
            return self._train(resume, progress, position, stop_after, stop)

    def _train(self, resume: bool, progress: bool, position: int, stop_after: int | None,
               stop: Any) -> list[dict[str, Any]]:
        from tqdm.auto import tqdm

        here = machine_record()
        commit = code_commit()  # the checkout as the run starts (its modules are loaded by now), not as it ends

        for m, mb in enumerate(self.members):
            (mb.out / "config.json").write_text(mb.cfg.to_json() + "\n")
            ckpt, log_path = mb.out / "checkpoint.pt", mb.out / "log.csv"
            if resume and ckpt.exists():
                self.load_checkpoint(m, ckpt)
                _truncate_log(log_path, mb.episode)
            else:
                mb.semantics, mb.arithmetic, mb.machines = self.semantics, self.arithmetic, []
                with open(log_path, "w", newline="") as fh:
                    csv.DictWriter(fh, LOG_FIELDS).writeheader()
            if here not in mb.machines:
                mb.machines.append(here)
            mb.last = mb.cfg.n_episodes if stop_after is None else min(mb.cfg.n_episodes, mb.episode + stop_after)
            mb.log_fh = open(log_path, "a", newline="")
            mb.log = csv.DictWriter(mb.log_fh, LOG_FIELDS)
        total = sum(mb.cfg.n_episodes for mb in self.members)
        done0 = sum(mb.episode for mb in self.members)
        c0 = self.members[0].cfg
        desc = (f"{c0.algorithm} {c0.size}x{c0.size} seed {c0.seed}" if self.n == 1
                else f"population of {self.n}, {c0.size}x{c0.size}")
        bar = tqdm(total=total, initial=done0, position=position, mininterval=2, desc=desc, disable=not progress)
        t0s = [time.perf_counter() - mb.wall_s for mb in self.members]
        t0 = min(t0s)  # wall_s of a member: time since its own (resumed) start
        stopping, flushed = False, time.perf_counter()
        try:
            with torch.inference_mode():  # no autograd here: each torch call dispatches faster
                while True:
                    if stop is not None and not stopping and stop.is_set():  # end the episodes under way, then stop
                        stopping = True
                        for mb in self.members:
                            mb.last = min(mb.last, mb.episode + int(mb.running))
                    active = [m for m, mb in enumerate(self.members) if mb.episode < mb.last]
                    if not active:
                        break
                    before = sum(mb.episode for mb in self.members)
                    self.tick(active, t0)
                    bar.update(sum(mb.episode for mb in self.members) - before)
                    if time.perf_counter() - flushed > LOG_FLUSH_S:
                        flushed = time.perf_counter()
                        for mb in self.members:
                            mb.log_fh.flush()
            if stopping:  # every member is between episodes: its checkpoint is where it stopped
                for m, mb in enumerate(self.members):
                    if 0 < mb.episode < mb.cfg.n_episodes:
                        mb.log_fh.flush()
                        self.save_checkpoint(m)
        finally:
            bar.close()
            for mb in self.members:
                mb.log_fh.close()
        summaries = []
        for m, mb in enumerate(self.members):
            if mb.episode == mb.cfg.n_episodes:
                state = self.net.member_state(m)
                torch.save(state, mb.out / "model.pt")
                net = QNetwork(mb.cfg.size, mb.cfg.hidden)
                net.load_state_dict(state)
                write_qvalues(mb.out / "qvalues.csv.gz", q_table(net, mb.cfg.size), mb.cfg.size)
                _gzip_copy(mb.out / "log.csv", mb.out / "log.csv.gz")
            summary = {"episodes": mb.episode, "env_steps": mb.env_steps, "updates": mb.updates,
                       "wall_s": round(mb.wall_s, 2), "final_epsilon": mb.epsilon, "population": self.n,
                       "semantics": mb.semantics or self.semantics, "arithmetic": mb.arithmetic or self.arithmetic,
                       "trained_by": commit,
                       "machine": here, "machines": mb.machines}
            rundir.write_json(mb.out / "summary.json", summary)
            summaries.append(summary)
        if stopping:
            where = ", ".join(f"{mb.out} at episode {mb.episode}" for mb in self.members if mb.episode < mb.cfg.n_episodes)
            raise Interrupted(f"training stopped on request; checkpoints saved ({where or 'every run had finished'}): "
                              "train again to resume from there")
        return summaries

    # ------------------------------------------------------------------ checkpoints (one file per member)
    def save_checkpoint(self, m: int) -> None:
        mb = self.members[m]
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": mb.cfg.to_dict(),
            "episode": mb.episode, "updates": mb.updates, "env_steps": mb.env_steps,
            "epsilon": mb.epsilon, "wall_s": mb.wall_s, "semantics": mb.semantics or self.semantics,
            "arithmetic": mb.arithmetic or self.arithmetic, "machines": mb.machines,
            "model": self.net.member_state(m),
            "target": self.net.member_state(m, "target") if self.net.tA is not None else self.net.member_state(m),
            "optimizer": self.net.optimizer_state(m),
            "memory": self.memory.state(m),
            "rng": mb.rng.bit_generator.state,
            "sampler": mb.sampler.state_dict(),
        }
        path = mb.out / "checkpoint.pt"
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)  # never leave a half-written checkpoint behind

    def load_checkpoint(self, m: int, path: Path) -> None:
        mb = self.members[m]
        state = load_torch_file(path)
        if isinstance(state, dict) and state.get("format") in OLD_CHECKPOINT_FORMATS:
            raise ValueError(f"{path}: a checkpoint of the earlier single-run trainer ({state['format']}); its run cannot "
                             "continue bit-exactly under the population trainer: delete it to retrain the run")
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not an hsp-kit training checkpoint")
        rundir.check_config(DQNConfig.from_dict(state["config"], source=str(path)), mb.cfg, path, "checkpoint")
        self.net.set_member(m, state["model"])
        if self.net.tA is not None:
            self.net.set_member(m, state["target"], which="target")
        self.net.set_optimizer_state(m, state["optimizer"])
        self.memory.load(m, state["memory"], str(path))
        mb.rng.bit_generator.state = state["rng"]
        mb.sampler.load_state_dict(state["sampler"])
        mb.episode, mb.updates, mb.env_steps = int(state["episode"]), int(state["updates"]), int(state["env_steps"])
        mb.epsilon, mb.wall_s = float(state["epsilon"]), float(state["wall_s"])
        # A run resumed under other training semantics is recorded as such (never counted as finished).
        mb.semantics = self.semantics if rundir.semantics_of(state) == self.semantics else "mixed"
        mb.arithmetic = self.arithmetic if rundir.arithmetic_of(state) == self.arithmetic else "mixed"
        mb.machines = [m for m in state.get("machines", []) if isinstance(m, dict)]


class Trainer(PopulationTrainer):
    """A population of one: the ordinary single run (the same code path as any population)."""

    def __init__(self, cfg: DQNConfig, out_dir: str | Path, device: str = "cpu",
                 arithmetic: str = rundir.TRAINING_ARITHMETIC):
        super().__init__([cfg], [out_dir], device=device, arithmetic=arithmetic)
        self.cfg = cfg

    @property
    def env_steps(self) -> int:
        return self.members[0].env_steps

    @property
    def episode(self) -> int:
        return self.members[0].episode

    def train(self, resume: bool = True, progress: bool = True, position: int = 0,  # type: ignore[override]
              stop_after: int | None = None, stop: Any = None) -> dict[str, Any]:
        return super().train(resume, progress, position, stop_after, stop)[0]


def epsilon_reset_due(cfg: DQNConfig, episode: int, opened: bool) -> bool:
    """Whether epsilon is raised to ``cfg.eps_level`` at the start of ``episode`` (1-based): when the
    curriculum opened a level (``eps_resets="levels"``), at the paper schedule's level openings
    (``"schedule"``), or never (``"none"``)."""
    if cfg.eps_resets == "levels":
        return opened
    if cfg.eps_resets == "schedule":
        return episode in {lv.start_episode for lv in PAPER_SCHEDULES[cfg.size][1:]}
    return False


LOSS_SCALE = {
    "sum": lambda b: 2.0,
    "mean": lambda b: 2.0 / b,
    "keras_batched": lambda b: 2.0 / 3.0,
    "keras_per_sample": lambda b: 2.0 / 3.0,
}
"""dL/dq = scale * (q - y) for each ``DQNConfig.loss_reduction``."""


def _truncate_log(path: Path, episodes: int) -> None:
    """Keep the header and the first ``episodes`` rows (rows after the checkpoint are redone)."""
    lines = path.read_text().splitlines(keepends=True) if path.exists() else []
    if not lines:
        lines = [",".join(LOG_FIELDS) + "\n"]
    path.write_text("".join(lines[: 1 + episodes]))


def train_population(configs: list[DQNConfig], out_dirs: list[str | Path], progress: bool = True,
                     device: str = "cpu", stop: Any = None) -> list[dict]:
    """Train a population of runs (one folder each), resuming any that has a checkpoint; their summaries.

    The unit of work of a sweep: one :class:`PopulationTrainer` (all configs must share ``size`` and ``hidden``);
    ``stop`` as in :meth:`PopulationTrainer.train`.
    """
    return PopulationTrainer(configs, out_dirs, device=device).train(progress=progress, stop=stop)
