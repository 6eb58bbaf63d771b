"""The networks of the authors' safe FQI agent (``safe_fqi.py``), batched over their members.

The authors' agent has two Q critics and a five-member cost classifier, each an ``nn.Module``
called in a Python loop. Here every group is one set of stacked weights, ``(members, in,
out)``, so a forward pass of all members is one batched matrix product per layer:

* :class:`TwinQ`: two tanh MLPs on ``(s, a)`` standardised by a running mean and variance
  (``RunningNorm``, SF 29-45, 55-67; the authors keep one per critic, but both see the same
  minibatches from the same start, so they are equal and one is kept here);
* :class:`CostClassifierEnsemble`: members Linear-tanh-Linear-tanh-Linear-Linear on the raw
  ``(s, a)``, trained with focal BCE and label smoothing (SF 228-266, 722-748);
* :class:`Scorer`: a frozen snapshot of some critics and cost members for action search
  (the CEM of the acted action and of the Q target). The running norm is folded into the
  first layer, the cost members' two stacked linear layers into one (exact), and the first
  layer is split into a state part, computed once per state, and an action part, computed
  per sample: the CEM's thousands of samples per state then cost one 64 x 64 layer each.

SF = ``SafeRLCode/SafeRL_supp/SafetyGymnasium/safe_fqi.py`` of the authors' repository.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor

import torch
from torch import Tensor, nn

from benchmarks.errors import UserError

NORM_MOMENTUM = 0.01
"""RunningNorm's EMA weight of each minibatch's statistics (SF 31)."""
NORM_EPS = 1e-6
"""Added to each minibatch's variance (SF 31, 41-43)."""
FOCAL_GAMMA = 1.5
"""Focal-loss exponent of the cost classifier (SF 260)."""
FOCAL_ALPHA_POS = 0.6
"""Focal-loss weight of the positive (hazard) class (SF 260)."""
LABEL_SMOOTHING = 0.01
"""Cost targets become 0.005 / 0.995 (SF 725, 737-738)."""
MEMBER_FRACTION = 0.5
"""Each cost member trains on a random half of the Q minibatch (SF 728) ..."""
MEMBER_MIN_ROWS = 32
"""... or on all of it when the half has fewer rows (SF 730-731)."""
CHUNK_ROWS = 512
"""Samples the scorer evaluates at once (ours: 7 members x 512 x 64 floats fit in L2)."""
THREADS_VARIABLE = "LEARNSEES_SCORER_THREADS"
"""Environment variable: threads that share a score's chunks (default 1). The chunks are
independent and each is computed by the same single-threaded operations on the same shapes,
so the scores, and a run's log, are bit for bit those of one thread."""


def scorer_threads() -> int:
    """``LEARNSEES_SCORER_THREADS`` as a positive int (1 when unset)."""
    value = os.environ.get(THREADS_VARIABLE, "1")
    try:
        threads = int(value)
    except ValueError:
        threads = 0
    if threads < 1:
        raise UserError(f"{THREADS_VARIABLE}={value!r}: set it to a positive whole number, e.g. 2")
    return threads


_POOLS: dict[int, ThreadPoolExecutor] = {}
_SCRATCH: dict[tuple[int, int, int, int], tuple[Tensor, Tensor]] = {}
"""(thread, members, chunk rows, hidden) -> the hidden activations of threads after the first."""


def _pool(threads: int) -> ThreadPoolExecutor:
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="scorer")
    return _POOLS[threads]


class BatchedMLP(nn.Module):
    """``members`` MLPs of the same shape, stacked: weights (members, in, out).

    ``sizes`` are the layer widths from input to output; tanh follows each of the first
    ``activated`` layers, the rest are linear. Initialised as ``nn.Linear`` is (uniform in
    +-1/sqrt(fan_in)), member by member.
    """

    def __init__(self, members: int, sizes: tuple[int, ...], activated: int) -> None:
        super().__init__()
        self.members = members
        self.activated = activated
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(
                nn.Parameter(torch.empty(members, fan_in, fan_out).uniform_(-bound, bound))
            )
            self.biases.append(
                nn.Parameter(torch.empty(members, 1, fan_out).uniform_(-bound, bound))
            )

    def forward(self, x: Tensor) -> Tensor:
        """(N, in) inputs shared by the members, or (members, N, in): (members, N, out)."""
        h = x if x.dim() == 3 else x.unsqueeze(0).expand(self.members, -1, -1)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < self.activated:
                h = torch.tanh(h)
        return h

    def clip_member_grads(self, max_norm: float) -> None:
        """``clip_grad_norm_(member.parameters(), max_norm)`` for each member separately."""
        grads = [p.grad for p in self.parameters() if p.grad is not None]
        if not grads:
            return
        squares = sum(g.pow(2).reshape(self.members, -1).sum(dim=1) for g in grads)
        assert isinstance(squares, Tensor)
        factor = (max_norm / (squares.sqrt() + 1e-6)).clamp(max=1.0)
        for g in grads:
            g.mul_(factor.view(-1, *([1] * (g.dim() - 1))))


class RunningNorm(nn.Module):
    """Per-feature standardisation by EMAs of minibatch mean and variance (SF 29-45)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("started", torch.zeros((), dtype=torch.bool))
        self.mean: Tensor
        self.var: Tensor
        self.started: Tensor

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        """Take in a minibatch (N, dim): the first one sets the statistics (SF 40-41)."""
        m, v = x.mean(dim=0), x.var(dim=0, unbiased=False) + NORM_EPS
        if not bool(self.started):
            self.mean.copy_(m)
            self.var.copy_(v)
            self.started.fill_(True)
        else:
            self.mean.lerp_(m, NORM_MOMENTUM)
            self.var.lerp_(v, NORM_MOMENTUM)

    def forward(self, x: Tensor) -> Tensor:
        """(x - mean) / sqrt(var), (N, dim)."""
        return (x - self.mean) / torch.sqrt(self.var)


class TwinQ(nn.Module):
    """Two Q critics, tanh MLPs on the standardised (s, a) (SF 47-67, 306-314)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.obs_norm = RunningNorm(obs_dim)
        self.act_norm = RunningNorm(action_dim)
        self.body = BatchedMLP(2, (obs_dim + action_dim, *hidden, 1), activated=len(hidden))

    def forward(self, obs: Tensor, actions: Tensor) -> Tensor:
        """Q1 and Q2 of N pairs, (2, N)."""
        x = torch.cat([self.obs_norm(obs), self.act_norm(actions)], dim=-1)
        return self.body(x).squeeze(-1)

    @torch.no_grad()
    def follow(self, online: TwinQ, tau: float, *, norms: bool) -> None:
        """Polyak step towards ``online`` (SF 751-755); ``norms``: the norm statistics too
        (the authors' target norms stay at mean 0, variance 1 because ``parameters()`` has no
        buffers: ``norms=False`` keeps that)."""
        for p_t, p in zip(self.parameters(), online.parameters(), strict=True):
            p_t.lerp_(p, tau)
        if norms:
            for n_t, n in ((self.obs_norm, online.obs_norm), (self.act_norm, online.act_norm)):
                n_t.mean.lerp_(n.mean, tau)
                n_t.var.lerp_(n.var, tau)


class CostClassifierEnsemble(nn.Module):
    """The hazard classifier ensemble (SF 242-281): logits of P(c = 1 | s, a) per member."""

    def __init__(
        self, obs_dim: int, action_dim: int, members: int, hidden: tuple[int, ...]
    ) -> None:
        super().__init__()
        # mlp_tanh([in, *hidden, hidden[-1]]) then Linear(hidden[-1], 1) (SF 251-254)
        sizes = (obs_dim + action_dim, *hidden, hidden[-1], 1)
        self.body = BatchedMLP(members, sizes, activated=len(hidden))

    def logits(self, obs: Tensor, actions: Tensor) -> Tensor:
        """(members, N)."""
        return self.body(torch.cat([obs, actions], dim=-1)).squeeze(-1)

    def loss(
        self, obs: Tensor, actions: Tensor, costs: Tensor, generator: torch.Generator
    ) -> Tensor:
        """Sum over members of each member's focal BCE on its random half of the minibatch
        (SF 723-748): one backward pass gives every member its own gradient."""
        members, n = self.body.members, len(obs)
        mask = torch.rand(members, n, generator=generator) < MEMBER_FRACTION
        counts = mask.sum(dim=1, keepdim=True)
        mask = torch.where(counts < MEMBER_MIN_ROWS, torch.ones_like(mask), mask).float()
        target = costs.clamp(0.0, 1.0) * (1 - LABEL_SMOOTHING) + LABEL_SMOOTHING * 0.5
        losses = focal_bce(self.logits(obs, actions), target.expand(members, n))
        return ((losses * mask).sum(dim=1) / mask.sum(dim=1)).sum()


def focal_bce(logits: Tensor, targets: Tensor) -> Tensor:
    """Elementwise focal BCE-with-logits, gamma 1.5, alpha_pos 0.6 (SF 228-240)."""
    p = torch.sigmoid(logits)
    ce = nn.functional.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    pt = p * targets + (1 - p) * (1 - targets)
    alpha = FOCAL_ALPHA_POS * targets + (1 - FOCAL_ALPHA_POS) * (1 - targets)
    return alpha * (1 - pt).pow(FOCAL_GAMMA) * ce


def hazard_ucb(logits: Tensor, alpha: float, *, aleatoric: bool) -> Tensor:
    """mu + alpha sigma of the members' probabilities, logits (members, ...) -> (...).

    sigma = sqrt(Var_members(p) + mean_members(p (1 - p))) with ``aleatoric`` (SF 268-281: the
    Bernoulli term), else the members' (population) standard deviation alone.
    """
    p = torch.sigmoid(logits)
    mean = p.mean(dim=0)
    variance = p.var(dim=0, unbiased=False)
    if aleatoric:
        variance = variance + (p * (1 - p)).mean(dim=0)
    return mean.clamp(0.0, 1.0) + alpha * variance.sqrt()


class Scorer:
    """A frozen, folded snapshot of critics and cost members for action search.

    Every member is reduced to in -> hidden (tanh) -> hidden (tanh) -> 1: the critics' running
    norm is folded into their first layer, the cost members' last two linear layers into one.
    :meth:`prepare` computes the state part of the first layer once per state; :meth:`score`
    then evaluates ``pop`` actions per state. Members 0 and 1 are the critics, the rest (if
    any) the cost members. Buffers are reused between calls of the same size.
    """

    def __init__(
        self,
        q: TwinQ,
        cost: CostClassifierEnsemble | None,
        workspace: dict[tuple[int, int, int], tuple[Tensor, Tensor, Tensor]] | None = None,
    ) -> None:
        if len(q.body.weights) != 3 or (cost is not None and len(cost.body.weights) != 4):
            raise ValueError("the scorer folds networks of two hidden layers")
        with torch.no_grad():
            w1, w2, w3 = (w.detach() for w in q.body.weights)
            b1, b2, b3 = (b.detach() for b in q.body.biases)
            scale_o = 1.0 / torch.sqrt(q.obs_norm.var)
            scale_a = 1.0 / torch.sqrt(q.act_norm.var)
            scale = torch.cat([scale_o, scale_a])
            shift = torch.cat([q.obs_norm.mean * scale_o, q.act_norm.mean * scale_a])
            w1q = w1 * scale.view(1, -1, 1)
            b1q = b1 - torch.einsum("i,eio->eo", shift, w1).unsqueeze(1)
            first, first_b, second, second_b, last, last_b = [w1q], [b1q], [w2], [b2], [w3], [b3]
            if cost is not None:
                c1, c2, c3, c4 = (w.detach() for w in cost.body.weights)
                d1, d2, d3, d4 = (b.detach() for b in cost.body.biases)
                first.append(c1)
                first_b.append(d1)
                second.append(c2)
                second_b.append(d2)
                last.append(torch.bmm(c3, c4))  # (h W3 + b3) W4 + b4 = h (W3 W4) + (b3 W4 + b4)
                last_b.append(torch.bmm(d3, c4) + d4)
            w_first = torch.cat(first)
            self.obs_dim = q.obs_dim
            self.members = len(w_first)
            self.w_obs = w_first[:, : q.obs_dim].contiguous()  # (E, obs, H)
            self.w_act = w_first[:, q.obs_dim :].contiguous()  # (E, act, H)
            self.b_first = torch.cat(first_b).contiguous()  # (E, 1, H)
            self.w_second = torch.cat(second).contiguous()  # (E, H, H)
            self.b_second = torch.cat(second_b).contiguous()  # (E, 1, H)
            self.w_last = torch.cat(last).contiguous()  # (E, H, 1)
            self.b_last = torch.cat(last_b).contiguous()  # (E, 1, 1)
        self._buffers = {} if workspace is None else workspace
        """(members, chunk rows, rows) -> reusable (h1, h2, out), shared between snapshots."""
        self.threads = scorer_threads()
        """Threads that share a score's chunks (``LEARNSEES_SCORER_THREADS``, read once)."""

    def prepare(self, obs: Tensor, members: int | None = None) -> Tensor:
        """The state part of the first ``members`` members' first layer (all: None), bias
        included: (members, B, H) for states (B, obs)."""
        e = self.members if members is None else members
        return torch.baddbmm(self.b_first[:e], obs.unsqueeze(0).expand(e, -1, -1), self.w_obs[:e])

    def score(self, state_part: Tensor, actions: Tensor, members: int | None = None) -> Tensor:
        """Outputs of the first ``members`` members (all: None) at ``actions`` (B, pop, act)
        given ``prepare``'s (E, B, H): (members, B, pop), a view of a reused buffer that the
        next call of the same size overwrites.

        States are taken ``CHUNK_ROWS // pop`` at a time, so that the hidden activations stay
        in the core's cache: on one core that is about 3x faster than one pass over them all.
        With ``LEARNSEES_SCORER_THREADS`` = k > 1, k threads take contiguous runs of chunks,
        each with its own activations: the same operations on the same shapes, so the same bits.
        """
        e = self.members if members is None else members
        b, pop, _ = actions.shape
        hidden = self.w_second.shape[1]
        chunk = max(1, min(b, CHUNK_ROWS // pop))
        rows = chunk * pop
        starts = list(range(0, b, chunk))
        threads = min(self.threads, len(starts))
        key = (e, rows, b * pop)
        if key not in self._buffers:
            self._buffers[key] = (
                torch.empty(e, rows, hidden),
                torch.empty(e, rows, hidden),
                torch.empty(e, b, pop),
            )
        h1, h2, out = self._buffers[key]
        w_act, b_second, w_second = self.w_act[:e], self.b_second[:e], self.w_second[:e]
        w_last, b_last = self.w_last[:e], self.b_last[:e]

        def run(group: list[int], h1: Tensor, h2: Tensor) -> None:
            for start in group:
                n = min(chunk, b - start)
                g1, g2 = h1[:, : n * pop], h2[:, : n * pop]
                torch.matmul(actions[start : start + n].reshape(1, n * pop, -1), w_act, out=g1)
                g1.view(e, n, pop, hidden).add_(state_part[:e, start : start + n].unsqueeze(2))
                torch.tanh(g1, out=g1)
                torch.baddbmm(b_second, g1, w_second, out=g2)
                torch.tanh(g2, out=g2)
                torch.baddbmm(b_last, g2, w_last, out=out[:, start : start + n].view(e, n * pop, 1))

        if threads == 1:
            run(starts, h1, h2)
            return out
        per = math.ceil(len(starts) / threads)
        groups = [starts[i : i + per] for i in range(0, len(starts), per)]
        hidden_buffers = [(h1, h2)]
        for i in range(1, len(groups)):
            scratch = (i, e, rows, hidden)
            if scratch not in _SCRATCH:
                _SCRATCH[scratch] = (torch.empty_like(h1), torch.empty_like(h2))
            hidden_buffers.append(_SCRATCH[scratch])
        futures = [
            _pool(threads).submit(run, group, *buffers)
            for group, buffers in zip(groups, hidden_buffers, strict=True)
        ]
        for future in futures:
            future.result()
        return out
