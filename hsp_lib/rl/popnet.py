"""Table 5's Q-network for a *population* of N agents at once: stacked weights, explicit maths.

One :class:`PopulationNet` holds the weights of N independent networks of the same shape as stacked
tensors (``W[l]`` of shape ``(N, out, in)``, ``b[l]`` of shape ``(N, out)``), their RMSprop state and
(optionally) their target networks. Every operation is batched over the population dimension and
independent per member (batched matrix products, per-member reductions), so a member computes the
same numbers alone as inside a population; ``tests/test_population.py`` checks that bit for bit.

The forward and backward passes are written out by hand (no autograd): the network is a 4-layer MLP and
the loss touches one output per sample, so the hand-written pass is short, exact and about twice as
fast as autograd at this size. The first layer uses the empty room's structure (see
:mod:`hsp_lib.rl.agent`): the observation is a constant ``base`` plus the agent's three entries, so
``W1 @ obs = W1 @ base + W1[:, idx] @ delta`` and ``dL/dW1 = outer(sum_b g_b, base) + g_b * delta at idx``.
On the CPU the first layer's pass, a dense channel's gradient and the optimiser's step run as small C++
loops (:mod:`~hsp_lib.rl.rmsprop_kernel`) that compute the float32 operations of the torch code beside
them in its order (the same bits; ``tests/test_speed.py``), and the cells' index arithmetic in numpy. The
acting pass (:meth:`PopulationNet.q_values`) and a whole update without target networks
(:meth:`PopulationNet.dqn_step`) run those operations from C++ in one call each (the same bits;
``tests/test_one_call.py``).

The optimiser is RMSprop exactly as ``torch.optim.RMSprop`` computes it, op for op (no momentum, not
centred; ``lr``, ``rho`` and ``eps`` shared by the population)::

    v <- rho * v + (1 - rho) * g**2
    w <- w - lr * g / (sqrt(v) + eps)        (or sqrt(v + eps), DQNConfig.rms_eps_in_sqrt)

A member that must not learn at a step (its update is not due, or it has finished) is put back exactly
as it was after the fused step.
"""
from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch

from . import rmsprop_kernel
from .agent import QNetwork
from .gridworld import AGENT, EMPTY, GOAL, N_ACTIONS, check_size, obs_size

TINY = torch.finfo(torch.float32).tiny
"""The smallest normal float32."""


@functools.lru_cache(maxsize=8)
def clamp_is_exact(eps: float) -> bool:
    """Whether ``sqrt(TINY) + eps == eps`` in float32 (``sqrt(TINY)`` is 1.1e-19: true for any ``eps`` above
    about 1e-11), so that clamping RMSprop's ``v`` at ``TINY`` before the root changes no result."""
    return bool(torch.tensor(TINY).sqrt().add(eps) == torch.tensor(eps, dtype=torch.float32))


def room_base(size: int) -> torch.Tensor:
    """The observation of the empty room without the agent (flat, float32)."""
    n = check_size(size) - 2
    base = np.empty((n, n, 3), np.float32)
    base[:] = EMPTY
    base[n - 1, n - 1] = GOAL
    return torch.from_numpy(base.reshape(-1))


def initial_state(size: int, hidden: tuple[int, ...], seed: int, init: str = "torch") -> dict[str, torch.Tensor]:
    """A Q-network's initial ``state_dict`` from ``seed``: ``torch.manual_seed(seed); QNetwork(size, hidden)``
    (``init="torch"``), then for ``"keras"`` Glorot-uniform weights and zero biases drawn after it, layer by
    layer (the Keras ``Dense`` default)."""
    torch.manual_seed(seed)
    net = QNetwork(size, hidden)
    if init == "keras":
        for layer in net.net:
            if isinstance(layer, torch.nn.Linear):
                torch.nn.init.xavier_uniform_(layer.weight)
                torch.nn.init.zeros_(layer.bias)
    elif init != "torch":
        raise ValueError(f"init {init!r}: must be 'torch' or 'keras'")
    return net.state_dict()


class PopulationNet:
    """The weights, RMSprop state and target networks of N Q-networks of one shape.

    The first layer is held by observation channel, transposed: ``A[k][n, cell]`` (a row of H1 weights) is
    ``W1[:, cell * 3 + k]`` of member n, so that a cell's weights are one contiguous row to read or update.
    Channel 0 (object type) is nonzero in every cell of the room, so its gradient is dense. Channels 1
    (colour) and 2 (state) are zero in the room except at the goal's colour, so their gradient is zero
    except in the columns of the cells the minibatch's agents stand in (and the goal's colour): the
    optimiser decays their squares (``v <- rho v``, what RMSprop does with a zero gradient, exactly) and
    updates just those columns, the same numbers as the dense step at a third of its cost.
    """

    def __init__(self, size: int, hidden: tuple[int, ...], n: int, device: str | torch.device = "cpu"):
        self.size, self.hidden, self.n = check_size(size), tuple(hidden), int(n)
        self.device = torch.device(device)
        self.dims = [obs_size(size), *self.hidden, N_ACTIONS]
        self.cells = (size - 2) ** 2
        base = room_base(size).view(self.cells, 3).to(self.device)
        self.base = [base[:, k].contiguous() for k in range(3)]  # the room, per channel
        self.nz = [torch.nonzero(bk).flatten() for bk in self.base]  # cells where the room is nonzero, per channel
        self.dense = [len(nz) > self.cells // 2 for nz in self.nz]
        self.agent = torch.tensor(AGENT[:2], dtype=torch.float32, device=self.device)
        # the agent's observation minus the room's, per (cell, direction) (row cell * 4 + dir) and channel
        agent = torch.stack([self.agent[0].expand(self.cells, 4), self.agent[1].expand(self.cells, 4),
                             torch.arange(4, device=self.device).float().expand(self.cells, 4)], -1)
        self.deltas = (agent - base.unsqueeze(1)).view(-1, 3)
        self.offsets = (torch.arange(self.n, device=self.device) * self.cells).unsqueeze(1)
        self._deltas_np, self._offsets_np = self.deltas.cpu().numpy(), self.offsets.cpu().numpy()
        f32, dev = torch.float32, self.device
        h1 = self.dims[1]
        self.A = [torch.zeros((self.n, self.cells, h1), dtype=f32, device=dev) for _ in range(3)]
        self.W = [torch.zeros((self.n, o, i), dtype=f32, device=dev)
                  for i, o in zip(self.dims[1:], self.dims[2:])]  # layers 2..L
        self.b = [torch.zeros((self.n, o), dtype=f32, device=dev) for o in self.dims[1:]]
        self.vA = [torch.zeros_like(a) for a in self.A]
        self.vW = [torch.zeros_like(w) for w in self.W]
        self.vb = [torch.zeros_like(b) for b in self.b]
        self.tA: list[torch.Tensor] | None = None  # target weights (None: no member has a target network)
        self.tW: list[torch.Tensor] | None = None
        self.tb: list[torch.Tensor] | None = None

    _STATE = ("A", "W", "b", "vA", "vW", "vb", "tA", "tW", "tb")

    # ------------------------------------------------------------------ members <-> QNetwork state_dicts
    def layer_names(self) -> list[tuple[str, str]]:
        """The ``QNetwork`` state_dict keys of each layer's weight and bias (``net.0.weight``, ...)."""
        return [(f"net.{2 * i}.weight", f"net.{2 * i}.bias") for i in range(len(self.b))]

    def _first_dense(self, A: list[torch.Tensor], m: int) -> torch.Tensor:
        return torch.stack([a[m].t() for a in A], -1).reshape(A[0].shape[2], -1)  # (H1, cells * 3)

    def set_member(self, m: int, state: dict[str, torch.Tensor], which: str = "online") -> None:
        A, W, b = (self.A, self.W, self.b) if which == "online" else (self.tA, self.tW, self.tb)
        assert A is not None and W is not None and b is not None
        names = self.layer_names()
        w1 = state[names[0][0]].view(self.dims[1], self.cells, 3)
        for k in range(3):
            A[k][m].copy_(w1[:, :, k].t())
        for (kw, _), w in zip(names[1:], W):
            w[m].copy_(state[kw])
        for (_, kb), bb in zip(names, b):
            bb[m].copy_(state[kb])

    def member_state(self, m: int, which: str = "online") -> dict[str, torch.Tensor]:
        A, W, b = (self.A, self.W, self.b) if which == "online" else (self.tA, self.tW, self.tb)
        if A is None or W is None or b is None:
            raise ValueError("this population has no target networks")
        names = self.layer_names()
        out = {names[0][0]: self._first_dense(A, m).clone().cpu()}
        for (kw, _), w in zip(names[1:], W):
            out[kw] = w[m].clone().cpu()
        for (_, kb), bb in zip(names, b):
            out[kb] = bb[m].clone().cpu()
        return out

    def optimizer_state(self, m: int) -> dict[str, Any]:
        """RMSprop's square averages in ``QNetwork.parameters()`` order (the layout of torch's optimiser)."""
        sq = [self._first_dense(self.vA, m).clone().cpu(), self.vb[0][m].clone().cpu()]
        for w, b in zip(self.vW, self.vb[1:]):
            sq += [w[m].clone().cpu(), b[m].clone().cpu()]
        return {"square_avg": sq}

    def set_optimizer_state(self, m: int, state: dict[str, Any]) -> None:
        sq = state["square_avg"]
        v1 = sq[0].view(self.dims[1], self.cells, 3)
        for k in range(3):
            self.vA[k][m].copy_(v1[:, :, k].t())
        self.vb[0][m].copy_(sq[1])
        for i, (w, b) in enumerate(zip(self.vW, self.vb[1:])):
            w[m].copy_(sq[2 + 2 * i])
            b[m].copy_(sq[3 + 2 * i])

    def init_member(self, m: int, seed: int, init: str = "torch") -> None:
        """Member m's initial weights: exactly ``initial_state(size, hidden, seed, init)``."""
        self.set_member(m, initial_state(self.size, self.hidden, seed, init))

    def enable_targets(self) -> None:
        self.tA = [a.clone() for a in self.A]
        self.tW = [w.clone() for w in self.W]
        self.tb = [b.clone() for b in self.b]

    def sync_targets(self, mask: torch.Tensor) -> None:
        """Copy online -> target for the members where ``mask`` (N,) is true."""
        assert self.tA is not None and self.tW is not None and self.tb is not None
        for t, w in zip(self.tA + self.tW + self.tb, self.A + self.W + self.b):
            sel = mask.view(-1, *([1] * (w.dim() - 1)))
            t.copy_(torch.where(sel, w, t))

    def subset(self, rows: list[int]) -> PopulationNet:
        """A population of the members ``rows`` (copies); :meth:`write_back` returns their new state."""
        sub = PopulationNet.__new__(PopulationNet)
        sub.__dict__.update(self.__dict__)
        ix = torch.tensor(rows, device=self.device)
        sub.n = len(rows)
        for name in self._STATE:
            ts = getattr(self, name)
            setattr(sub, name, None if ts is None else [t.index_select(0, ix) for t in ts])
        return sub

    def write_back(self, rows: list[int], sub: PopulationNet) -> None:
        ix = torch.tensor(rows, device=self.device)
        for name in self._STATE:
            mine, theirs = getattr(self, name), getattr(sub, name)
            if mine is not None:
                for t, s in zip(mine, theirs):
                    t.index_copy_(0, ix, s)

    # ------------------------------------------------------------------ maths
    def room(self, A: list[torch.Tensor], b1: torch.Tensor) -> torch.Tensor:
        """``b1 + W1 @ base`` (N, H1): the first layer's pre-activation in the empty room, per member (only
        the channels and cells where the room is nonzero)."""
        z = b1
        for k in range(3):
            if self.dense[k]:
                z = z + torch.matmul(self.base[k], A[k])
            elif len(self.nz[k]):
                z = z + torch.matmul(self.base[k][self.nz[k]], A[k].index_select(1, self.nz[k]))
        return z

    def cells_of(self, states: torch.Tensor):
        """For states (N, B, 3): each sample's cell (N, B), its row in ``A[k]`` viewed as (N * cells, H1)
        (N * B,) and its agent-minus-room table (N, B, 3). On the CPU the same integers and gather in numpy
        (fewer and cheaper calls); :meth:`cells_of_reference` is the torch version, used on other devices."""
        if self.device.type != "cpu":
            return self.cells_of_reference(states)
        st = states.numpy()
        cell = (st[..., 0] - 1) * (self.size - 2) + (st[..., 1] - 1)
        flat = (cell + self._offsets_np[: st.shape[0]]).reshape(-1)
        return torch.from_numpy(cell), torch.from_numpy(flat), torch.from_numpy(self._deltas_np[cell * 4 + st[..., 2]])

    def cells_of_reference(self, states: torch.Tensor):
        """:meth:`cells_of` in torch operations."""
        x, y, d = states[..., 0], states[..., 1], states[..., 2]
        cell = (x - 1) * (self.size - 2) + (y - 1)  # (N, B)
        flat = (cell + self.offsets[: states.shape[0]]).view(-1)
        return cell, flat, self.deltas[cell * 4 + d]  # the agent's cell minus the room, per channel

    def _first(self, A: list[torch.Tensor], b1: torch.Tensor, states: torch.Tensor, room: torch.Tensor | None = None):
        """First layer pre-activation (N, B, H1) from states (N, B, 3), and what its gradient needs.
        ``room``: :meth:`room` of these weights, if already computed."""
        n, bsz = states.shape[0], states.shape[1]
        cell, flat, table = self.cells_of(states)
        deltas = table.unbind(-1)
        z1 = self.room(A, b1) if room is None else room
        kernel = rmsprop_kernel.kernel() if self.device.type == "cpu" else None
        if kernel is not None:  # the loop below in one pass (the same float32 products and sums, in order)
            z = kernel.first_layer(z1, A[0], A[1], A[2], flat, table, bsz)
            if z is not None:
                return z, cell, deltas
        z1 = z1.unsqueeze(1)
        for k in range(3):  # plus the agent's cell: one row of weights per sample and channel
            rows = A[k].view(-1, A[k].shape[2]).index_select(0, flat).view(n, bsz, -1)
            z1 = z1 + rows * deltas[k].unsqueeze(2)
        return z1, cell, deltas

    def forward(self, states: torch.Tensor, target: bool = False, keep: bool = False, room: torch.Tensor | None = None):
        """Q-values (N, B, 3) of states (N, B, 3); with ``keep`` also the activations for :meth:`backward`.
        ``room``: :meth:`room` of these weights, if already computed."""
        A, W, b = (self.tA, self.tW, self.tb) if target else (self.A, self.W, self.b)
        assert A is not None and W is not None and b is not None
        z, cell, deltas = self._first(A, b[0], states, room)
        acts, hs = [z], []
        h = torch.relu(z)
        hs.append(h)
        for i, w in enumerate(W):
            z = torch.baddbmm(b[i + 1].unsqueeze(1), h, w.transpose(1, 2))
            if i < len(W) - 1:
                acts.append(z)
                h = torch.relu(z)
                hs.append(h)
        return (z, (cell, deltas, acts, hs)) if keep else z

    @staticmethod
    def head(cache, stop: int):
        """The :meth:`forward` cache of the first ``stop`` samples of each member (views, no copies)."""
        cell, deltas, acts, hs = cache
        return (cell[:, :stop], tuple(d[:, :stop] for d in deltas), [t[:, :stop] for t in acts],
                [t[:, :stop] for t in hs])

    def backward(self, gq: torch.Tensor, cache, fused: bool = False):
        """Gradients from ``gq`` = dL/dQ (N, B, 3): ``(gA, gW, gb)``; ``gA[k]`` is dense (N, cells, H1) for a
        dense channel, else ``(cells, grads)``: the cells (N, L) whose rows have a nonzero gradient
        (repeats allowed) and that gradient (N, L, H1). ``fused``: the fused arithmetic's ops (the same
        gradient, rounded alike up to the order of the row sums; see the comments)."""
        cell, deltas, acts, hs = cache
        L = len(self.W)
        gW: list[torch.Tensor] = [torch.empty(0)] * L
        gb: list[torch.Tensor] = [torch.empty(0)] * (L + 1)
        g = gq
        for i in range(L - 1, -1, -1):
            gW[i] = torch.bmm(g.transpose(1, 2), hs[i])
            gb[i + 1] = g.sum(1)
            g = torch.bmm(g, self.W[i])
            # ReLU's gradient: zero where the activation is not positive (fused: one op; the reference's product
            # by the mask gives -0 for negative gradients there, a sign of zero that changes no later sum)
            g = torch.ops.aten.threshold_backward(g, acts[i], 0) if fused else g * (acts[i] > 0)
        n, bsz, h1 = g.shape
        gsum = g.sum(1)  # (N, H1)
        gb[0] = gsum
        same = (cell.unsqueeze(2) == cell.unsqueeze(1)).float()  # (N, B, B): samples in the same cell
        gA: list[Any] = []
        kernel = rmsprop_kernel.kernel() if fused and self.device.type == "cpu" else None
        for k in range(3):
            if self.dense[k] and kernel is not None:  # the fused branch below in one call (the same bits)
                gk = kernel.dense_grad(self.base[k], gsum, g, cell, deltas[k])
                if gk is not None:
                    gA.append(gk)
                    continue
            contrib = g * deltas[k].unsqueeze(2)  # (N, B, H1): each sample's gradient at its cell's row
            if self.dense[k]:
                gk = self.base[k].view(1, -1, 1) * gsum.unsqueeze(1)  # outer(room, sum_b g_b)
                if fused:  # one row add per sample, into gk viewed as (N * cells, H1)
                    gk.view(-1, h1).index_add_(0, (cell + self.offsets[:n]).reshape(-1), contrib.reshape(-1, h1))
                else:
                    gk.scatter_add_(1, cell.unsqueeze(2).expand(n, bsz, h1), contrib)
                gA.append(gk)
            else:
                rows = torch.bmm(same, contrib)  # each sample's cell's summed gradient, per sample
                where = cell
                nz = self.nz[k]
                if len(nz):  # rows the room itself feeds (the goal's colour): room * sum_b g_b there
                    room = self.base[k][nz].view(1, -1, 1) * gsum.unsqueeze(1)  # (N, |nz|, H1)
                    hit = (cell.unsqueeze(2) == nz).float()  # (N, B, |nz|): a sample in such a cell
                    rows = rows + torch.bmm(hit, room)
                    rows = torch.cat([rows, room + torch.bmm(hit.transpose(1, 2), contrib)], 1)
                    where = torch.cat([cell, nz.expand(n, len(nz))], 1)
                gA.append((where, rows))
        return gA, gW, gb

    def rmsprop(self, grads, lr: float, rho: float, eps: float, frozen: list[int] | None = None,
                eps_in_sqrt: bool = False) -> None:
        """One RMSprop step of every member, the update of :meth:`rmsprop_reference` with one difference of
        rounding: the square root is correctly rounded (IEEE 754's ``sqrt``, the CPU's instruction), where
        torch's float32 ``sqrt`` on the CPU (MKL's vector math) may be off by an ulp. It runs in one pass over
        each tensor (:mod:`~hsp_lib.rl.rmsprop_kernel`) where that kernel is built and the tensors suit it,
        else in torch operations with the root taken in float64 and rounded to float32 (the correctly rounded
        value, so the same numbers). Both use ``sqrt(max(v, tiny))`` for ``sqrt(v)``: ``sqrt(tiny) + eps``
        rounds to ``eps`` exactly, as ``sqrt(0) + eps`` does, wherever :func:`clamp_is_exact` (elsewhere the
        plain root is taken), and torch's ``sqrt`` of exactly 0 (a unit that never fired, a cell never
        visited) is 20-30x slower here than of other values. The members in ``frozen`` are left bit-for-bit
        as they were. With ``eps_in_sqrt`` (Keras 3's ``sqrt(v + eps)``) the step is the reference's."""
        if eps_in_sqrt:
            self.rmsprop_reference(grads, lr, rho, eps, frozen, eps_in_sqrt=True)
            return
        gA, gW, gb = grads
        keep = None
        if frozen:
            ix = torch.tensor(frozen, device=self.device)
            keep = [(t, t.index_select(0, ix)) for t in self.A + self.W + self.b + self.vA + self.vW + self.vb]
        sparse = [k for k, g in enumerate(gA) if isinstance(g, tuple)]
        dense = [(p, v, g) for p, v, g in zip(self.A, self.vA, gA) if not isinstance(g, tuple)]
        ps, vs, gs = (list(t) for t in zip(*dense, *zip(self.W + self.b, self.vW + self.vb, gW + gb)))
        kernel = rmsprop_kernel.kernel() if self.device.type == "cpu" and clamp_is_exact(eps) else None
        rmsprop_dense_(ps, vs, gs, lr, rho, eps, kernel)
        for k in sparse:  # v decays everywhere (a zero gradient), then the rows with a gradient step
            where, grad = gA[k]
            p, v = self.A[k], self.vA[k]
            flat = (where + self.offsets[: p.shape[0]]).view(-1)
            if kernel is not None and kernel.rmsprop_rows_(p, v, flat, grad, lr, rho, eps):
                continue
            h1 = p.shape[2]  # the same numbers in torch ops (repeated rows hold equal values; the last one is kept)
            v.mul_(rho)
            vc = v.view(-1, h1).index_select(0, flat).view_as(grad)
            pc = p.view(-1, h1).index_select(0, flat).view_as(grad)
            if kernel is not None and grad.is_contiguous():
                kernel.rmsprop_(pc, vc, grad, lr, rho, eps, 1.0)  # v decayed above
            else:
                vc.addcmul_(grad, grad, value=1 - rho)
                pc.addcdiv_(grad, self._denominators([vc], eps)[0], value=-lr)
            v.view(-1, h1).index_copy_(0, flat, vc.view(-1, h1))
            p.view(-1, h1).index_copy_(0, flat, pc.view(-1, h1))
        if keep is not None:
            for t, saved in keep:
                t.index_copy_(0, ix, saved)

    def q_values(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``(room, q)``: :meth:`room` of the online weights and the Q-values (N, B, 3) of states (N, B, 3), the
        ops of ``room`` and :meth:`forward` in their order called from C++ in one call (the same bits), or None
        where that call does not apply here (another device, no kernel): the caller then calls those two."""
        kernel = rmsprop_kernel.kernel() if self.device.type == "cpu" else None
        if kernel is None or not hasattr(kernel, "q_values_"):
            return None
        cell, flat, table = self.cells_of(states)
        out = kernel.q_values_(self.A, self.W, self.b, self.base, self.nz, self.dense, cell, flat, table)
        return (out[0], out[1]) if out else None

    def dqn_step(self, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor, s2: torch.Tensor, done: torch.Tensor,
                 gamma: torch.Tensor, scale: torch.Tensor, lr: float, rho: float, eps: float,
                 room: torch.Tensor | None = None, eps_in_sqrt: bool = False) -> torch.Tensor | None:
        """One fused update of every member on its whole minibatch, without target networks (the bootstrap
        from the online network, one forward pass over ``[s; s2]``): the ops of the trainer's fused step
        (:meth:`forward`, :meth:`backward` with ``fused``, :meth:`rmsprop`) in their order, called from C++ in
        one call (:mod:`~hsp_lib.rl.rmsprop_kernel`'s ``dqn_step_``), so the same bits without Python's cost
        per op. ``gamma``, ``scale`` (N,): the discount and dL/dQ's factor per member; ``room``: :meth:`room`
        of the current weights, if already computed; ``eps_in_sqrt``: RMSprop as :meth:`rmsprop` computes it
        then (:meth:`rmsprop_reference`'s ops). The squared errors' sums (N,), or None, nothing touched, where
        the step does not apply here (target networks, another device, no kernel, an ``eps`` where
        :func:`clamp_is_exact` fails without ``eps_in_sqrt``): the caller then takes the torch step."""
        fits = self.device.type == "cpu" and self.tA is None and (eps_in_sqrt or clamp_is_exact(eps))
        kernel = rmsprop_kernel.kernel() if fits else None
        if kernel is None or not hasattr(kernel, "dqn_step_"):
            return None
        both = torch.cat([s, s2], 1)
        cell, flat, table = self.cells_of(both)
        empty = torch.empty(0)
        out = kernel.dqn_step_(self.A, self.W, self.b, self.vA, self.vW, self.vb, self.base, self.nz, self.dense,
                               empty if room is None else room, cell, flat, table, a, r, done, gamma, scale,
                               self.offsets, lr, rho, eps, eps_in_sqrt)
        return out

    @staticmethod
    def _denominators(vs: list[torch.Tensor], eps: float) -> list[torch.Tensor]:
        """``sqrt(v) + eps`` of each tensor, the root correctly rounded (see :meth:`rmsprop`)."""
        src = torch._foreach_clamp_min(vs, TINY) if clamp_is_exact(eps) else vs
        den = [torch.sqrt(v.double()).float() for v in src]  # float64's root rounds to float32's correct one
        torch._foreach_add_(den, eps)
        return den

    def rmsprop_reference(self, grads, lr: float, rho: float, eps: float, frozen: list[int] | None = None,
                          eps_in_sqrt: bool = False) -> None:
        """The readable reference of :meth:`rmsprop`: one RMSprop step of every member, exactly
        ``torch.optim.RMSprop``'s (``foreach=False``) ops, tensor by tensor (with ``eps_in_sqrt`` the
        denominator is ``sqrt(v + eps)``, Keras 3's, instead of ``sqrt(v) + eps``); the members in ``frozen``
        are left bit-for-bit as they were (their rows are saved and put back)."""
        gA, gW, gb = grads
        keep = None
        if frozen:
            ix = torch.tensor(frozen, device=self.device)
            keep = [(t, t.index_select(0, ix)) for t in self.A + self.W + self.b + self.vA + self.vW + self.vb]
        dense = [(p, v, g) for p, v, g in zip(self.A, self.vA, gA) if not isinstance(g, tuple)]
        for p, v, g in dense + list(zip(self.W + self.b, self.vW + self.vb, gW + gb)):
            v.mul_(rho).addcmul_(g, g, value=1 - rho)
            p.addcdiv_(g, v.add(eps).sqrt_() if eps_in_sqrt else v.sqrt().add_(eps), value=-lr)
        for p, v, g in zip(self.A, self.vA, gA):
            if isinstance(g, tuple):  # zero gradient outside the given rows: there v decays, p stays
                where, grad = g
                v.mul_(rho)
                rows = torch.arange(p.shape[0], device=self.device).unsqueeze(1)
                vc = v[rows, where].addcmul_(grad, grad, value=1 - rho)
                pc = p[rows, where].addcdiv_(grad, vc.add(eps).sqrt_() if eps_in_sqrt else vc.sqrt().add_(eps), value=-lr)
                v[rows, where] = vc
                p[rows, where] = pc
        if keep is not None:
            for t, saved in keep:
                t.index_copy_(0, ix, saved)


def rmsprop_dense_(ps: list[torch.Tensor], vs: list[torch.Tensor], gs: list[torch.Tensor], lr: float, rho: float,
                   eps: float, kernel: Any | None) -> None:
    """The RMSprop step of :meth:`PopulationNet.rmsprop` on whole tensors, in place: weights ``ps``, square
    averages ``vs``, gradients ``gs``. Every tensor in one call of the one-pass ``kernel``
    (:func:`~hsp_lib.rl.rmsprop_kernel.kernel`, or None) where it is given and the tensors suit it, else the
    same numbers in ``torch._foreach`` operations (the root correctly rounded: :meth:`PopulationNet._denominators`)."""
    if kernel is None or not kernel.rmsprop_all_(ps, vs, gs, lr, rho, eps, rho):
        torch._foreach_mul_(vs, rho)
        torch._foreach_addcmul_(vs, gs, gs, value=1 - rho)
        den = PopulationNet._denominators(vs, eps)
        torch._foreach_addcdiv_(ps, gs, den, value=-lr)


def dense_first_grad(net: PopulationNet, gA) -> torch.Tensor:
    """The first layer's gradient as the dense (N, H1, cells * 3) tensor of ``QNetwork`` (for tests)."""
    n, h1 = net.n, net.dims[1]
    out = torch.zeros((n, net.cells, h1, 3), device=net.device)
    rows = torch.arange(n, device=net.device).unsqueeze(1)
    for k, g in enumerate(gA):
        if isinstance(g, tuple):
            where, grad = g
            out[..., k][rows, where] = grad
        else:
            out[..., k] = g
    return out.permute(0, 2, 1, 3).reshape(n, h1, -1)
