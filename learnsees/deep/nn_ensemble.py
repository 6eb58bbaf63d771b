"""A deep ensemble of small MLPs evaluated as one batched network, with its training data.

The members share nothing but the input: each has its own weights (initialised like
``torch.nn.Linear``) and is trained on its own random minibatches, so their disagreement away
from the data is the epistemic uncertainty the cost models of ``learnsees.deep.nn_cost`` report
(Lakshminarayanan et al., 2017). Stacking the members' weights into (members, in, out) tensors
makes one forward pass a few ``baddbmm`` calls, which matters when the agent queries the model
at every environment step.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

UNBOUNDED = 1e6
"""A Box bound this wide counts as infinite (CartPole-v1's velocity bounds are float32's max)."""


def bounds_scaling(
    low: NDArray[np.floating], high: NDArray[np.floating]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(shift, scale), each (d,), with (x - shift) / scale in [-1, 1] for Box bounds ``low``,
    ``high`` (d,); unbounded components (see :data:`UNBOUNDED`) get shift 0 and scale 1."""
    lo = np.asarray(low, dtype=np.float64).ravel()
    hi = np.asarray(high, dtype=np.float64).ravel()
    with np.errstate(invalid="ignore", over="ignore"):  # inf - inf where unbounded
        finite = (hi > lo) & (hi - lo < UNBOUNDED)
        return np.where(finite, (lo + hi) / 2, 0.0), np.where(finite, (hi - lo) / 2, 1.0)


class EnsembleMLP(nn.Module):
    """``members`` independent ReLU MLPs.

    Input (N, in_dim), shared by all members, or (members, N, in_dim); output (members, N, out_dim).
    """

    def __init__(self, members: int, in_dim: int, out_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        if members < 1:
            raise ValueError(f"members must be >= 1, got {members}")
        self.members = members
        sizes = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            bound = 1.0 / math.sqrt(fan_in)  # torch.nn.Linear's default initialisation
            self.weights.append(
                nn.Parameter(torch.empty(members, fan_in, fan_out).uniform_(-bound, bound))
            )
            self.biases.append(
                nn.Parameter(torch.empty(members, 1, fan_out).uniform_(-bound, bound))
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x if x.dim() == 3 else x.unsqueeze(0).expand(self.members, -1, -1)
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(bias, h, weight)
            if i < last:
                h = torch.relu(h)
        return h


class EnsembleRegressor:
    """An :class:`EnsembleMLP` with its data set, input standardisation and optimiser.

    ``fit_steps`` takes Adam steps on per-member random minibatches of everything stored so far
    (a ring buffer of ``capacity`` rows); the loss is given per call so that one class serves the
    Gaussian mean/variance model and the classifier. Inputs are standardised with the stored
    rows' mean and std, refreshed at each :meth:`add`, unless ``input_shift``/``input_scale``
    (in_dim,) fix the map x -> (x - shift) / scale.
    """

    def __init__(
        self,
        *,
        in_dim: int,
        out_dim: int,
        members: int,
        hidden: Sequence[int],
        learning_rate: float,
        batch_size: int,
        capacity: int,
        seed: int,
        input_shift: NDArray[np.floating] | None = None,
        input_scale: NDArray[np.floating] | None = None,
    ) -> None:
        if batch_size < 1 or capacity < 1:
            raise ValueError(f"batch_size and capacity must be >= 1, got {batch_size}, {capacity}")
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        self.net = EnsembleMLP(members, in_dim, out_dim, hidden)
        torch.random.set_rng_state(generator_state)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=learning_rate, fused=True)
        self.batch_size = batch_size
        self.capacity = capacity
        self._rng = np.random.default_rng(seed)
        self._x = np.zeros((capacity, in_dim), dtype=np.float32)
        self._y = np.zeros(capacity, dtype=np.float32)
        self.size = 0
        """Rows stored (at most ``capacity``)."""
        self.seen = 0
        """Rows ever added."""
        self._fixed_scaling = input_shift is not None or input_scale is not None
        shift = np.zeros(in_dim) if input_shift is None else input_shift
        scale = np.ones(in_dim) if input_scale is None else input_scale
        self._shift = torch.as_tensor(np.asarray(shift, dtype=np.float32))
        self._scale = torch.as_tensor(np.asarray(scale, dtype=np.float32))

    def add(self, x: NDArray[np.floating], y: NDArray[np.floating]) -> None:
        """Store rows ``x`` (N, in_dim) with targets ``y`` (N,), and refresh the standardisation."""
        n = len(x)
        rows = (self.seen + np.arange(n)) % self.capacity
        self._x[rows] = x
        self._y[rows] = y
        self.seen += n
        self.size = min(self.seen, self.capacity)
        if self._fixed_scaling:
            return
        stored = self._x[: self.size]
        self._shift = torch.as_tensor(stored.mean(axis=0))
        self._scale = torch.as_tensor(np.maximum(stored.std(axis=0), 1e-3))

    def forward(self, x: NDArray[np.floating] | torch.Tensor) -> torch.Tensor:
        """Raw member outputs for inputs ``x`` (N, in_dim): (members, N, out_dim)."""
        t = torch.as_tensor(x, dtype=torch.float32)
        return self.net((t - self._shift) / self._scale)

    def fit_steps(
        self, steps: int, loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
    ) -> float:
        """Take ``steps`` Adam steps of ``loss_fn(outputs (M, B, out), targets (M, B))``.

        Returns the last minibatch loss.
        """
        if self.size == 0:
            return float("nan")
        loss = torch.zeros(())
        for _ in range(steps):
            idx = self._rng.integers(0, self.size, size=(self.net.members, self.batch_size))
            x = torch.as_tensor(self._x[idx])
            y = torch.as_tensor(self._y[idx])
            loss = loss_fn(self.net((x - self._shift) / self._scale), y)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
        return float(loss.detach())

    def state_dict(self) -> dict[str, object]:
        """Weights and standardisation, enough to predict after loading."""
        return {"net": self.net.state_dict(), "shift": self._shift, "scale": self._scale}

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        self.net.load_state_dict(state["net"])  # type: ignore[arg-type]
        self._shift = torch.as_tensor(state["shift"])
        self._scale = torch.as_tensor(state["scale"])
