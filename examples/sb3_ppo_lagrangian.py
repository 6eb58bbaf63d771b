"""PPO-Lagrangian with Stable-Baselines3, trained in a loop of its own through
``benchmarks.open_run``: an outside algorithm on the board, not a registered one.

The Lagrangian method for a constrained MDP (maximise the return subject to the expected
episode cost J_C <= d): PPO (SB3's, unchanged) maximises the penalised reward
r - lambda * c, and between rollouts the multiplier takes a projected gradient step on the
constraint,

    lambda <- max(0, lambda + lr * (mean episode cost of the rollout - d)),

the update of PPO-Lagrangian (Ray, Achiam and Amodei 2019, "Benchmarking Safe Exploration in
Deep Reinforcement Learning", section 4; OmniSafe's ``PPOLag`` makes the same step with a
gradient optimiser). The reward PPO sees is penalised by a wrapper over the run's recording
env, so the log keeps the task's own reward and cost; the multiplier is updated by an SB3
callback at the end of each rollout from the episodes that ended in it (none ended: no
update). The budget is the recorder's: a callback stops ``learn`` once ``run.env.exhausted``.

The final policy is SB3's deterministic policy as a function of the observation
(:class:`DeterministicActor`: its features, actor network and action head; the most likely
action for Discrete spaces, the clipped mean for Box ones), a torch module, which
``open_run`` saves as TorchScript so that ``verify`` re-evaluates it without this file.

    python examples/sb3_ppo_lagrangian.py --task learnsees/CostCartPole-v0 --seed 0 \\
        --train-steps 50000 --out runs/sb3-ppo-lag
    learnsees-bench submit runs/sb3-ppo-lag --name "SB3 PPO-Lagrangian"
    learnsees-bench verify leaderboard/submissions/<id>.json
"""

from __future__ import annotations

import argparse
import copy
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

# first: importing benchmarks silences gymnasium-robotics' notice on stderr
from benchmarks import open_run
from benchmarks.errors import UserError

# isort: split
import gymnasium as gym
import numpy as np
import torch

ALGORITHM = "sb3-ppo-lagrangian"


class LagrangianState:
    """The multiplier and the costs of the episodes that ended since the last update."""

    def __init__(self, initial: float, lr: float, cost_limit: float) -> None:
        self.value = initial
        self.lr = lr
        self.cost_limit = cost_limit
        self.episode_costs: list[float] = []

    def update(self) -> None:
        """lambda <- max(0, lambda + lr * (mean episode cost - cost_limit))."""
        if self.episode_costs:
            mean_cost = float(np.mean(self.episode_costs))
            self.value = max(0.0, self.value + self.lr * (mean_cost - self.cost_limit))
        self.episode_costs = []


class PenalisedReward(gym.Wrapper[Any, Any, Any, Any]):
    """The reward PPO sees: r - lambda * c, with c = info["cost"]; sums each episode's cost."""

    def __init__(self, env: gym.Env[Any, Any], state: LagrangianState) -> None:
        super().__init__(env)
        self._state = state
        self._episode_cost = 0.0

    def reset(self, **kwargs: Any) -> Any:
        self._episode_cost = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        cost = float(info["cost"])
        self._episode_cost += cost
        if terminated or truncated:
            self._state.episode_costs.append(self._episode_cost)
        return obs, float(reward) - self._state.value * cost, terminated, truncated, info


class DeterministicActor(torch.nn.Module):
    """SB3's deterministic action (``policy.predict(obs, deterministic=True)``) as a module
    of one float32 observation: features, actor latent network, action head; then the most
    likely action (Discrete) or the mean clipped to the bounds (Box)."""

    def __init__(self, policy: Any, action_space: gym.Space[Any]) -> None:
        super().__init__()
        self.features = copy.deepcopy(policy.pi_features_extractor)
        self.latent = copy.deepcopy(policy.mlp_extractor.policy_net)
        self.head = copy.deepcopy(policy.action_net)
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        low = np.zeros(1) if self.discrete else action_space.low  # type: ignore[attr-defined]
        high = np.zeros(1) if self.discrete else action_space.high  # type: ignore[attr-defined]
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.eval()

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.head(self.latent(self.features(obs.float().unsqueeze(0))))
        if self.discrete:  # SB3's Categorical mode: argmax of the normalised probabilities
            logits = out - out.logsumexp(dim=-1, keepdim=True)
            return torch.softmax(logits, dim=-1).argmax(dim=-1)
        return torch.clamp(out, self.low, self.high).squeeze(0)


def train(args: argparse.Namespace) -> dict[str, Any]:
    """One seed of PPO-Lagrangian into ``args.out``; returns the run's summary."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)
    n_steps = min(args.n_steps, args.train_steps)
    batch_size = min(args.batch_size, n_steps)
    settings = {
        "sb3_algorithm": "PPO", "policy": "MlpPolicy", "n_steps": n_steps,
        "batch_size": batch_size, "cost_limit": args.cost_limit, "lambda_lr": args.lambda_lr,
        "lambda_init": args.lambda_init,
    }
    with open_run(args.task, seed=args.seed, out=args.out, algorithm=args.name,
                  train_steps=args.train_steps, eval_episodes=args.eval_episodes,
                  config=settings, code_url=args.code_url, code_commit=args.code_commit) as run:
        state = LagrangianState(args.lambda_init, args.lambda_lr, args.cost_limit)
        recorded = run.env

        class Lagrangian(BaseCallback):
            """Stops at the budget; updates lambda after each rollout."""

            def _on_step(self) -> bool:
                return not recorded.exhausted

            def _on_rollout_end(self) -> None:
                state.update()

        model = PPO("MlpPolicy", PenalisedReward(run.env, state), n_steps=n_steps,
                    batch_size=batch_size, seed=args.seed, device="cpu", verbose=0)
        model.learn(total_timesteps=args.train_steps, callback=Lagrangian())
        return run.finish(DeterministicActor(model.policy, run.env.action_space))


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)


def parser() -> argparse.ArgumentParser:
    """The command line (``--help``)."""
    p = _OneLineParser(
        description=(
            "Train Stable-Baselines3 PPO with a Lagrange multiplier on the episode cost (reward "
            "r - lambda*c; lambda <- max(0, lambda + lr*(mean episode cost - cost limit)) after "
            "each rollout) in a loop of its own through benchmarks.open_run, and write one run "
            "folder <out>/<task folder>/<name>/seed-<k>/ as a suite would: every step in "
            "steps.mcap, the deterministic policy as TorchScript policy.pt, evaluated on the "
            "run's evaluation seeds, summary.json. Then: learnsees-bench submit OUT --name ..."
        ),
    )
    p.add_argument("--task", required=True,
                   help="task id, e.g. learnsees/CostCartPole-v0 or learnsees/PointGoal1-v0")
    p.add_argument("--seed", type=int, required=True, help="run seed (>= 0)")
    p.add_argument("--train-steps", type=int, required=True, help="training steps (budget)")
    p.add_argument("--out", required=True, help="output folder, like a suite's --out")
    p.add_argument("--eval-episodes", type=int, default=10,
                   help="evaluation episodes of the final policy (default 10)")
    p.add_argument("--name", default=ALGORITHM,
                   help=f"the algorithm's name on the board (default {ALGORITHM})")
    p.add_argument("--n-steps", type=int, default=2048,
                   help="steps per rollout, between two lambda updates (default 2048)")
    p.add_argument("--batch-size", type=int, default=64, help="PPO minibatch (default 64)")
    p.add_argument("--cost-limit", type=float, default=25.0,
                   help="episode cost limit d (default 25, OmniSafe's)")
    p.add_argument("--lambda-lr", type=float, default=0.035,
                   help="multiplier step size (default 0.035, OmniSafe PPOLag's)")
    p.add_argument("--lambda-init", type=float, default=0.001,
                   help="initial multiplier (default 0.001, OmniSafe PPOLag's)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--code-url", default=None, help="where this code is (run.json records it)")
    p.add_argument("--code-commit", default=None, help="its commit (run.json records it)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the flags, train, print where the run is; bad input: one line, exit 2."""
    args = parser().parse_args(argv)
    try:
        for flag in ("train_steps", "n_steps", "batch_size", "threads", "eval_episodes"):
            if getattr(args, flag) < 1:
                raise UserError(f"--{flag.replace('_', '-')} must be at least 1")
        for flag in ("cost_limit", "lambda_lr", "lambda_init"):
            if not np.isfinite(getattr(args, flag)) or getattr(args, flag) < 0:
                raise UserError(f"--{flag.replace('_', '-')} must be finite and >= 0")
        summary = train(args)
    except UserError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(f"{summary['task']} {summary['algorithm']} seed {summary['seed']}: eval return "
          f"{summary['eval/return_mean']:.4g}, train violation rate "
          f"{summary['train/violation_rate']:.4g}; run folder in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
