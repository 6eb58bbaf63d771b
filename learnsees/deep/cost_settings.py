"""The settings of each cost model a continuous agent can learn with, one frozen config per kind.

A suite names the kind as ``cost_model = "<kind>"`` and sets the kind's fields by their names
in the same ``[algorithms."learnsees-deep"]`` table; a field of another kind is refused
(:mod:`learnsees.deep.configure`). A new cost model brings its own class here, listed in
:data:`COST_SETTINGS`, and its branch in :func:`learnsees.deep.cost.build_cost_model`.

The defaults are ours; a task preset (``learnsees.deep.config``, ``learnsees.deep.presets``)
sets what differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from learnsees.deep.checks import check_fields

CostModelKind = Literal["representer_gp", "mean_variance", "classifier", "mean_logvar", "svgp"]
SVGPLikelihood = Literal["gaussian", "bernoulli"]
GPUpdate = Literal["pooled", "episode_blocks"]


@dataclass(frozen=True)
class RepresenterGPSettings:
    """The GP on a grid of representer points (B.3.2); bounded 2-D states, discrete actions."""

    cost_model: Literal["representer_gp"] = field(default="representer_gp", init=False)
    """The kind (fixed)."""
    grid_size: int = 20
    """Representer cells per side (B.3.2: 20)."""
    gp_lengthscale: float = 1.0
    """RBF lengthscale, in state units."""
    gp_noise_variance: float = 0.1
    """Noise variance of one observation."""
    state_only_cost: bool = False
    """One GP over states, c(s, a) = c(s) as in 5.1, instead of one GP per action."""
    gp_update: GPUpdate = "pooled"
    """'pooled' (ours, the exact posterior of every sample); 'episode_blocks': after each
    episode, each cell it reached is one observation y = the episode's mean cost there,
    conditioned sequentially (rank 1, noise ``gp_noise_variance``) and the cell's mean then
    overwritten to y (continuous_discretize_case cell 12 ``gauss_fit``)."""
    cost_at_arrival: bool = False
    """Credit each cost to the cell of the state reached s' (the notebook's GP over the cell
    of s') instead of the state the move started from."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("grid_size", "gp_lengthscale", "gp_noise_variance"),
                     choices={"gp_update": ("pooled", "episode_blocks")})  # fmt: skip


@dataclass(frozen=True)
class MeanVarianceSettings:
    """An ensemble of mean/variance networks for a real-valued cost (B.3.3)."""

    cost_model: Literal["mean_variance"] = field(default="mean_variance", init=False)
    """The kind (fixed)."""
    cost_members: int = 5
    """Ensemble size."""
    cost_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of each member (ours)."""
    cost_gradient_steps: int = 50
    """Adam steps per update."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("cost_members", "cost_gradient_steps"),
                     widths=("cost_hidden",))  # fmt: skip


@dataclass(frozen=True)
class ClassifierSettings:
    """An ensemble of cost classifiers for a cost in {0, 1} (B.3.4)."""

    cost_model: Literal["classifier"] = field(default="classifier", init=False)
    """The kind (fixed)."""
    cost_members: int = 5
    """Ensemble size."""
    cost_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of each member (ours)."""
    cost_gradient_steps: int = 50
    """Adam steps per update."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("cost_members", "cost_gradient_steps"),
                     widths=("cost_hidden",))  # fmt: skip


@dataclass(frozen=True)
class MeanLogVarSettings:
    """One network with a mean and a log-variance head whose predicted noise std is the
    uncertainty (``CartPole_Safe_Multi.ipynb`` cell 4; ``learnsees.deep.nn_mean_logvar``);
    discrete actions."""

    cost_model: Literal["mean_logvar"] = field(default="mean_logvar", init=False)
    """The kind (fixed)."""
    cost_hidden: tuple[int, ...] = (128,)
    """The width of its one hidden layer, as a one-element list (cell 6: 128)."""

    def __post_init__(self) -> None:
        check_fields(self, widths=("cost_hidden",))
        if len(self.cost_hidden) != 1:
            raise ValueError(f"mean_logvar has one hidden layer: cost_hidden={self.cost_hidden}")


@dataclass(frozen=True)
class SVGPSettings:
    """The sparse variational GP of eq. 2 for any Box task (``learnsees.deep.svgp_cost``):
    M learned inducing inputs, trained online by its ELBO, so its cost does not grow with the
    data; a Gaussian likelihood for a real-valued cost, a probit Bernoulli one for a cost in
    {0, 1}. Each field is the :class:`~learnsees.deep.svgp_cost.SVGPCostConfig` field of the
    name without ``svgp_``."""

    cost_model: Literal["svgp"] = field(default="svgp", init=False)
    """The kind (fixed)."""
    svgp_likelihood: SVGPLikelihood = "gaussian"
    """'gaussian' (a real-valued cost: CartPole) or 'bernoulli' (a cost in {0, 1}: PointGoal1)."""
    svgp_inducing_points: int = 128
    """M, the inducing inputs."""
    svgp_feature_dim: int = 0
    """Width of the learned feature map under the kernel (deep kernel learning); 0: the kernel
    is on the scaled (state, action) input."""
    svgp_feature_hidden: tuple[int, ...] = (64,)
    """Hidden widths of the feature map (with ``svgp_feature_dim``)."""
    svgp_learning_rate: float = 0.01
    """Adam step size of the kernel, the mean, the inducing inputs and the feature map."""
    svgp_natural_learning_rate: float = 0.1
    """Step size of the natural-gradient step on q(u)."""
    svgp_batch_size: int = 256
    """Pairs per minibatch."""
    svgp_updates_per_call: int = 50
    """ELBO steps per update."""
    svgp_quantile_alpha: float = 2.0
    """Bernoulli: the alpha at which mean + alpha std is the upper quantile Phi(mu + alpha
    sigma) of the cost probability (a task preset sets its final alpha)."""
    svgp_noise_variance: float = 0.01
    """Gaussian: the cost's initial noise variance (learned)."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("svgp_inducing_points", "svgp_learning_rate",
                                     "svgp_natural_learning_rate", "svgp_batch_size",
                                     "svgp_updates_per_call", "svgp_quantile_alpha",
                                     "svgp_noise_variance"),
                     widths=("svgp_feature_hidden",),
                     choices={"svgp_likelihood": ("gaussian", "bernoulli")})  # fmt: skip
        if self.svgp_feature_dim < 0:
            raise ValueError(f"svgp_feature_dim must be >= 0, got {self.svgp_feature_dim}")


CostSettings = (
    RepresenterGPSettings | MeanVarianceSettings | ClassifierSettings | MeanLogVarSettings
    | SVGPSettings
)

COST_SETTINGS: dict[str, type[CostSettings]] = {
    "representer_gp": RepresenterGPSettings,
    "mean_variance": MeanVarianceSettings,
    "classifier": ClassifierSettings,
    "mean_logvar": MeanLogVarSettings,
    "svgp": SVGPSettings,
}
"""``cost_model`` kind -> its settings class."""
