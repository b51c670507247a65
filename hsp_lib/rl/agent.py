"""The DQN agent of the paper: hyperparameters and the Q-network (the replay memory is in ``training``).

The network is Table 5's MLP (input 108/588, 512-256-64-3, ReLU, linear output; 449,539 parameters on
16x16), trained with RMSprop (lr 0.00025, rho 0.95, eps 0.01) on the mean squared error. Table 6 gives
the rest (memory 2000, minibatch 64, epsilon 1.0 x 0.9995 per episode down to 0.001, 50 steps).
What the paper leaves open is a named field of :class:`DQNConfig`; the ``paper`` profile fixes it.

Fast path. In the empty room the observation is a constant grid (empty cells and the goal) except
for the agent's cell, so the first layer's product ``W @ obs`` equals ``W @ base`` plus the agent
cell's three columns times the change at that cell. :meth:`QNetwork.q_states` computes the *same*
network that way from ``(x, y, dir)`` states; :meth:`QNetwork.forward` is the ordinary dense forward
pass on observations. The tests prove the two equal (values and gradients) on every state.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from .checks import check_fields
from .gridworld import AGENT, EMPTY, GOAL, MAX_STEPS, N_ACTIONS, check_size, obs_size

LOSS_READINGS = ("sum", "mean", "keras_batched", "keras_per_sample")
"""The values of :attr:`DQNConfig.loss_reduction`."""
EPS_DECAY_PER = ("episode", "update")
"""The values of :attr:`DQNConfig.eps_decay_per`."""
EPS_RESETS = ("levels", "schedule", "none")
"""The values of :attr:`DQNConfig.eps_resets`."""
INITS = ("torch", "keras")
"""The values of :attr:`DQNConfig.init`."""
ALGORITHMS = ("dqn", "hsp-dqn", "hsp-gated", "hsp-distance", "hsp-distance-gated", "reverse")
"""The values of :attr:`DQNConfig.algorithm` (the last three beyond the paper)."""


@dataclass
class DQNConfig:
    """Hyperparameters of one training run (DQN or HSP-DQN). Paper values unless marked *open*."""

    size: int = 16
    """Grid size, 8 or 16 (MiniGrid-Empty-8x8 / -16x16)."""
    algorithm: str = "hsp-dqn"
    """``dqn`` (uniform random starts), ``hsp-dqn`` (the paper's fixed schedule, Table 7 / Figure 6) or
    ``hsp-gated`` (beyond the paper: the next level opens when the rolling success rate passes a threshold).
    Beyond the paper, for comparison with the rooms with obstacles (:mod:`hsp_lib.rl.distance_curriculum`,
    :mod:`hsp_lib.rl.reverse_curriculum`): ``hsp-distance`` and ``hsp-distance-gated`` (the same two with levels
    by path distance to the goal instead of squares) and ``reverse`` (Florensa et al.'s reverse curriculum,
    its default parameters)."""
    n_episodes: int = 8000
    """Training episodes: 8000 on 16x16, 3000 on 8x8 (Table 6, Section 3)."""
    max_steps: int = MAX_STEPS
    """Steps before an episode times out (Table 6: 50)."""
    hidden: tuple[int, ...] = (512, 256, 64)
    """Hidden layer widths, ReLU (Table 5)."""
    lr: float = 0.00025
    """RMSprop learning rate (Table 5)."""
    rms_rho: float = 0.95
    """RMSprop decay rho (torch's ``alpha``; Table 5)."""
    rms_eps: float = 0.01
    """RMSprop epsilon (Table 5)."""
    rms_eps_in_sqrt: bool = False
    """*open* Where RMSprop adds its epsilon: ``False`` outside the square root, ``w -= lr g / (sqrt(v) + eps)``
    (torch, standalone Keras 2 and tf.keras' optimizer before 2.11); ``True`` inside it,
    ``w -= lr g / sqrt(v + eps)`` (tf.keras 2.11+ and Keras 3). With the paper's eps 0.01 the second caps the
    step at ``lr g / 0.1`` where the first allows ``lr g / 0.01``: ten times smaller steps wherever ``v`` is small."""
    memory: int = 2000
    """Replay memory capacity in transitions (Table 6)."""
    batch_size: int = 64
    """Minibatch size (Table 6)."""
    eps_start: float = 1.0
    """Initial epsilon of epsilon-greedy (Table 6)."""
    eps_decay: float = 0.9995
    """Epsilon is multiplied by this after every episode, or every update (``eps_decay_per``) (Table 6)."""
    eps_decay_per: str = "episode"
    """*open* When epsilon decays: ``"episode"`` (after every episode: Tables 1 and 2 print epsilon per episode
    block as 0.9995 ** episode, 1 > epsilon > 0.779 over episodes 1-500) or ``"update"`` (after every gradient
    update, where the Keras DQN template decays it, inside ``replay()``, which runs every step). The
    tables' step counts point to the second: 8x8 DQN takes 4127 steps over episodes 500-1000 at 99.8%
    success (8.3 a episode), which an agent acting at random 60-78% of the time cannot do."""
    eps_min: float = 0.001
    """Epsilon floor (Table 6)."""
    eps_level: float = 0.8
    """HSP-DQN: epsilon is raised to this when a new level opens (Section 3; Table 2 shows 0.800)."""
    eps_resets: str = "levels"
    """When epsilon is raised to ``eps_level``: ``"levels"`` when the start curriculum opens a level (the
    paper's HSP-DQN; DQN's uniform starts open none, so DQN never resets), ``"schedule"`` at the episodes
    where the paper's HSP schedule (Table 7) opens a level, whatever the starts (DQN with HSP's bursts of
    re-exploration), or ``"none"`` (HSP's curriculum without them). Beyond the paper: the last two separate
    the start curriculum from its epsilon resets."""
    gamma: float = 0.95
    """*open* Discount factor. The paper prints none; 0.95 is the value of the Keras DQN template whose
    memory of 2000 and epsilon schedule (1.0, x 0.9995, floor 0.001) the paper's Table 6 matches."""
    target_update: int = 0
    """*open* Copy the online network to a target network every this many updates; 0 = no target network
    (bootstrap from the online network, as the Keras template does). The paper mentions none."""
    learning_starts: int = 64
    """*open* Updates begin once the memory holds this many transitions (one minibatch)."""
    train_every: int = 1
    """*open* One gradient update every this many environment steps (the kit: every step)."""
    bootstrap_timeout: bool = False
    """*open* Whether a timed-out episode's last transition bootstraps from the next state. ``False`` treats
    the timeout as terminal (what the usual Keras template does); ``True`` is the textbook-correct choice,
    since the observation carries no clock."""
    loss_reduction: str = "sum"
    """*open* How the minibatch's squared errors make an update (gradient of each reading in brackets):
    ``mean`` one update on the batch mean (``2 (q - y) / B``); ``sum`` one update on the sum (``2 (q - y)``);
    ``keras_per_sample`` the literal Keras template: ``batch_size`` single-sample RMSprop steps in sequence per
    environment step, each target from the network as it is at that moment, Keras' ``mse`` over the 3 outputs
    (the other two copied from the prediction, so ``(q - y)**2 / 3``, gradient ``2 (q - y) / 3``);
    ``keras_batched`` its cheap batched counterpart, one update on the sum of those per-sample losses
    (``2 (q - y) / 3`` summed). The paper's Table 8 (331,681 steps in 8.3 h on an RTX 2070, about 90 ms per
    step) points to the template's 64 ``fit`` calls per step. ``keras_batched`` equals the literal reading to
    first order only while every single-sample step is linear in its gradient (``sqrt(v) << eps``) and no
    sample's step changes another's target; neither holds here: the 64 steps decay RMSprop's ``v`` 64 times
    per environment step and ``sqrt(v)`` reaches ``eps`` within a few updates. Measured by
    ``bench/train_throughput.py``: one environment step's weight change differs by 40-65% between the two.
    ``sum`` is ``keras_batched`` times 3."""
    gate_threshold: float = 0.9
    """hsp-gated: rolling success rate on the current region that opens the next level."""
    gate_window: int = 100
    """hsp-gated: episodes in the rolling success window (and the minimum stay on a level)."""
    init: str = "torch"
    """*open* The network's initial weights: ``"torch"`` (``nn.Linear``'s default: weights uniform in
    +-1/sqrt(fan_in) through Kaiming's formula, biases likewise) or ``"keras"`` (the Keras template's
    ``Dense`` default: Glorot-uniform weights, +-sqrt(6 / (fan_in + fan_out)), and zero biases). Both are
    drawn from the run's torch seed."""
    update_on_last_step: bool = True
    """*open* Whether the step that ends an episode (goal or timeout) is followed by a gradient update, as
    every other step is (``True``), or not (``False``: the Keras template's loop breaks on ``done`` before
    calling ``replay()``, so an episode of n steps makes n - 1 updates, and, under per-update decay, n - 1
    epsilon decays). The transition is stored either way."""
    seed: int = 0
    """Seed of everything random in the run: network init, starts, exploration, minibatches."""
    checkpoint_every: int = 500
    """Save a resumable checkpoint every this many episodes (and at the end)."""

    def __post_init__(self):
        self.hidden = tuple(self.hidden)
        self.validate()

    def validate(self) -> None:
        def need(cond, name, what):
            if not cond:
                raise ValueError(f"DQNConfig field {name!r} = {getattr(self, name)!r}: {what}")

        check_fields(type(self), dataclasses.asdict(self), "DQNConfig")     # types first, then ranges

        check_size(self.size)
        need(self.algorithm in ALGORITHMS, "algorithm", f"must be {', '.join(map(repr, ALGORITHMS[:-1]))} or {ALGORITHMS[-1]!r}")
        for name in ("n_episodes", "max_steps", "memory", "batch_size", "train_every", "gate_window", "checkpoint_every"):
            v = getattr(self, name)
            need(isinstance(v, int) and not isinstance(v, bool) and v > 0, name, "must be a positive integer")
        for name in ("target_update", "learning_starts", "seed"):
            v = getattr(self, name)
            need(isinstance(v, int) and not isinstance(v, bool) and v >= 0, name, "must be a non-negative integer")
        need(all(isinstance(h, int) and h > 0 for h in self.hidden) and len(self.hidden) >= 1, "hidden", "positive widths")
        for name in ("lr", "rms_eps"):
            need(getattr(self, name) > 0, name, "must be positive")
        for name in ("rms_rho", "gamma", "eps_decay"):
            need(0 < getattr(self, name) <= 1, name, "must be in (0, 1]")
        for name in ("eps_start", "eps_min", "eps_level", "gate_threshold"):
            need(0 <= getattr(self, name) <= 1, name, "must be in [0, 1]")
        need(self.init in INITS, "init", f"must be one of {', '.join(map(repr, INITS))}")
        need(self.eps_resets in EPS_RESETS, "eps_resets", f"must be one of {', '.join(map(repr, EPS_RESETS))}")
        need(self.eps_decay_per in EPS_DECAY_PER, "eps_decay_per", f"must be one of {', '.join(map(repr, EPS_DECAY_PER))}")
        need(self.loss_reduction in LOSS_READINGS, "loss_reduction", f"must be one of {', '.join(map(repr, LOSS_READINGS))}")
        need(self.batch_size <= self.memory, "batch_size", f"must not exceed memory ({self.memory})")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> DQNConfig:
        check_fields(cls, d, source)                      # a JSON object, each field of its type
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"{source}: unknown DQNConfig field(s) {unknown}")
        try:
            return cls(**d)
        except ValueError as e:                           # a range: name the file too
            raise ValueError(f"{source}: {e}") from None

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)


def fields_doc() -> dict[str, str]:
    """Field name -> its docstring, for the notebook's table of choices."""
    import ast
    import inspect

    cls = ast.parse(inspect.getsource(DQNConfig)).body[0]
    assert isinstance(cls, ast.ClassDef), "inspect.getsource(DQNConfig) parses to its class statement"
    out = {}
    for a, b in zip(cls.body, cls.body[1:]):
        # a field (``name: type = default``) followed by a string statement: that field's docstring
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            out[a.target.id] = " ".join(b.value.value.split())
    return out


# ----------------------------------------------------------------------------- network
class _SparseFirstLayer(torch.autograd.Function):
    """``weight @ (base + delta at idx) + bias`` for a batch, without the dense product.

    ``idx`` (B, 3): the three observation entries of the agent's cell; ``delta`` (B, 3): their change
    from ``base``. The gradient is the dense layer's exactly: ``outer(sum_b g_b, base)`` plus each
    sample's ``g_b * delta`` added at its three columns.
    """

    @staticmethod
    def forward(ctx, idx, delta, weight, bias, base):
        b = idx.shape[0]
        cols = torch.index_select(weight, 1, idx.reshape(-1)).view(weight.shape[0], b, 3)
        h = torch.addmv(bias, weight, base).unsqueeze(0) + (cols * delta.unsqueeze(0)).sum(-1).t()
        ctx.save_for_backward(idx, delta, base)
        return h

    @staticmethod
    def backward(ctx, g):
        idx, delta, base = ctx.saved_tensors
        gsum = g.sum(0)
        grad_w = torch.outer(gsum, base)
        grad_w.index_add_(1, idx.reshape(-1), (g.t().unsqueeze(-1) * delta.unsqueeze(0)).reshape(g.shape[1], -1))
        return None, None, grad_w, gsum, None


def mlp(dims: list[int]) -> nn.Sequential:
    """Linear layers of widths ``dims`` with a ReLU after each but the last (Table 5's network for
    ``[inputs, 512, 256, 64, 3]``), created first to last, so a seeded torch initialises them in that order."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims, dims[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Table 5's MLP. ``forward`` takes observations; ``q_states`` takes ``(x, y, dir)`` states."""

    base: torch.Tensor  # the empty room's observation, flat (a non-persistent buffer)

    def __init__(self, size: int, hidden: tuple[int, ...] = (512, 256, 64), n_actions: int = N_ACTIONS):
        super().__init__()
        self.size = check_size(size)
        self.net = mlp([obs_size(size), *hidden, n_actions])
        n = size - 2
        base = np.empty((n, n, 3), np.float32)
        base[:] = EMPTY
        base[n - 1, n - 1] = GOAL
        self.register_buffer("base", torch.from_numpy(base.reshape(-1)), persistent=False)
        self._n = n

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float())

    def q_states(self, states: torch.Tensor) -> torch.Tensor:
        """Q-values of ``(x, y, dir)`` states, shape (B, 3) -> (B, n_actions); equal to ``forward(encode(states))``."""
        first = self.net[0]
        x, y, d = states[:, 0], states[:, 1], states[:, 2]
        cell = (x - 1) * self._n + (y - 1)
        idx = cell[:, None] * 3 + torch.arange(3)  # the agent cell's three observation entries
        agent = torch.stack([torch.full_like(d, AGENT[0]), torch.full_like(d, AGENT[1]), d], 1).float()
        delta = agent - self.base[idx]  # how the observation differs from the empty grid there
        h = _SparseFirstLayer.apply(idx, delta, first.weight, first.bias, self.base)
        return self.net[1:](h)

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


def states_to_obs(size: int, states: np.ndarray) -> np.ndarray:
    """Dense observations of ``(x, y, dir)`` states (the same encoding as the env)."""
    from .fastgrid import BatchedGrid

    states = np.asarray(states, np.int64).reshape(-1, 3)
    g = BatchedGrid(size, len(states))
    g.x, g.y, g.d = states[:, 0], states[:, 1], states[:, 2]
    return g.observe()
