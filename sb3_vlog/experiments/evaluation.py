"""The paper's evaluation protocol, run in parallel: greedy and epsilon-greedy episodes on one VecEnv.

Every ``eval_freq`` env steps (the paper: ``max(T / 200, 5000)``) and once more at the end of
training, :class:`PaperEvalCallback` plays ``n_eval_episodes`` greedy episodes and as many
epsilon-greedy ones. The episodes of one protocol run side by side on a VecEnv of
``n_eval_episodes`` envs, one batched ``predict`` per step. Every evaluation reseeds the envs from the
evaluation's index, so a run and its resumed copy see the same episodes.

``evaluations.npz`` keeps SB3's ``EvalCallback`` keys for the greedy episodes (``timesteps``,
``results``, ``ep_lengths``, ``successes``) and adds ``eps_results``, ``eps_ep_lengths``,
``eps_successes`` for the epsilon-greedy ones, and ``eval_wall_s``, the seconds each evaluation took.

A VLOG model that acts on a sample of its prior also when greedy (the authors' protocol,
``policy_kwargs.deterministic_latent="sample"``) has a stochastic greedy policy; the third protocol
``"prior_mean"`` (keys ``mean_results``, ``mean_ep_lengths``, ``mean_successes``) plays its
deterministic greedy policy, the argmax of Q at the prior's mean, to compare like with like with a
method whose greedy policy is a deterministic argmax.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_vlog.common.masking import is_masking_supported

EVAL_SEED_STRIDE = 1_000
"""Evaluation ``k`` seeds its envs with ``seed + k * EVAL_SEED_STRIDE + i`` (env ``i``)."""

PROTOCOLS: tuple[str, ...] = ("greedy", "epsilon")
"""The paper's two evaluation protocols: greedy (epsilon 0) and the training epsilon."""

ALL_PROTOCOLS: tuple[str, ...] = (*PROTOCOLS, "prior_mean")
"""Every protocol: the paper's two and ``"prior_mean"``, greedy on the prior's mean (VLOG models)."""

PROTOCOL_PREFIX = {"greedy": "", "epsilon": "eps_", "prior_mean": "mean_"}
"""The prefix of each protocol's arrays in ``evaluations.npz``."""


def eval_protocols(model: BaseAlgorithm) -> tuple[str, ...]:
    """
    The protocols a run evaluates: the paper's two, plus ``"prior_mean"`` for a model whose greedy
    policy samples its latent (``deterministic_latent="sample"``), so its deterministic greedy
    policy is measured too.
    """
    net = getattr(model.policy, "q_net", None)
    return ALL_PROTOCOLS if getattr(net, "deterministic_latent", None) == "sample" else PROTOCOLS


@contextlib.contextmanager
def acting_on_prior_mean(model: BaseAlgorithm) -> Iterator[None]:
    """Within the block, ``predict(deterministic=True)`` of a VLOG model uses the prior's mean."""
    net: Any = model.policy.q_net
    saved = net.deterministic_latent
    net.deterministic_latent = "mean"
    try:
        yield
    finally:
        net.deterministic_latent = saved


def paper_eval_freq(steps: int) -> int:
    """The paper's evaluation interval: every ``max(T / 200, 5000)`` env steps for a budget of ``T``."""
    return max(steps // 200, 5000)


def make_eval_vec_env(env_fn: Callable[[], gym.Env], n_envs: int) -> DummyVecEnv:
    """A VecEnv of ``n_envs`` copies of ``env_fn()``, one per parallel evaluation episode."""
    if n_envs < 1:
        raise ValueError(f"n_eval_episodes must be >= 1, got {n_envs}.")
    return DummyVecEnv([env_fn] * n_envs)


def evaluate_episodes(
    model: BaseAlgorithm, env: DummyVecEnv, seed: int, deterministic: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    One episode on each env of ``env``, side by side: one batched ``predict`` per step over the
    episodes still running (a finished episode's env is not stepped again).

    The envs are stepped directly (``env.envs``), without the VecEnv's auto-reset and its copy of
    the infos at every step; the episodes are those SB3's ``evaluate_policy`` plays on the same
    VecEnv after ``env.seed(seed)`` (the tests check it).

    :param model: the model to evaluate (its ``predict`` takes a batch of observations and, for
        envs with action masks, ``action_masks``)
    :param env: a DummyVecEnv; env ``i`` is reset with seed ``seed + i``
    :param seed: the seed of env 0
    :param deterministic: greedy actions (else the model's epsilon-greedy ``predict``)
    :return: per-episode returns, lengths and success flags (``info["is_success"]`` of the last
        step, or 0), each of shape ``(env.num_envs,)``, in env order
    """
    envs = env.envs
    n = len(envs)
    masked = is_masking_supported(env)
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=np.int64)
    successes = np.zeros(n)
    observations: list[Any] = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    running = list(range(n))
    while running:
        batch = _stack([observations[i] for i in running])
        masks = np.stack([envs[i].get_wrapper_attr("action_masks")() for i in running]) if masked else None
        if masks is None:
            actions, _ = model.predict(batch, deterministic=deterministic)
        else:
            actions, _ = model.predict(batch, deterministic=deterministic, action_masks=masks)  # type: ignore[call-arg]
        still = []
        for i, action in zip(running, np.asarray(actions).reshape(len(running), -1), strict=True):
            act = action.item() if action.size == 1 else action
            observations[i], reward, terminated, truncated, info = envs[i].step(act)
            returns[i] += float(reward)
            lengths[i] += 1
            if terminated or truncated:
                successes[i] = float(info.get("is_success", 0.0))
            else:
                still.append(i)
        running = still
    return returns, lengths, successes


def _stack(observations: list[Any]) -> Any:
    """A batch from a list of single observations (Dict or array)."""
    if isinstance(observations[0], dict):
        return {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    return np.stack(observations)


class PaperEvalCallback(BaseCallback):
    """
    The paper's evaluation: every ``eval_freq`` env steps (and at the end of training),
    ``n_eval_episodes`` greedy and as many epsilon-greedy episodes, run in parallel.

    :param eval_env: a VecEnv with one env per evaluation episode (:func:`make_eval_vec_env`)
    :param eval_freq: env steps between evaluations (:func:`paper_eval_freq`)
    :param seed: base seed of the evaluation envs
    :param log_path: a directory where ``evaluations.npz`` is written after each evaluation (None: not written)
    :param protocols: which protocols to run (default the paper's two: ``"greedy"``, ``"epsilon"``;
        ``"prior_mean"`` adds VLOG's greedy policy on the prior mean, see :func:`eval_protocols`)
    :param total_timesteps: the run's budget: the evaluation at the end of training runs only once
        the model has reached it (a learn() cut short, e.g. before a resume, adds none)
    :param verbose: 1 prints a line per evaluation
    """

    def __init__(
        self,
        eval_env: DummyVecEnv,
        eval_freq: int,
        seed: int = 0,
        log_path: str | Path | None = None,
        protocols: tuple[str, ...] = PROTOCOLS,
        total_timesteps: int | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq must be >= 1 env step, got {eval_freq}.")
        unknown = set(protocols) - set(ALL_PROTOCOLS)
        if unknown or not protocols:
            raise ValueError(f"protocols must be a non-empty subset of {ALL_PROTOCOLS}, got {protocols}.")
        self.eval_env = eval_env
        self.eval_freq = eval_freq
        self.seed = seed
        self.protocols = tuple(protocols)
        self.log_path = Path(log_path) / "evaluations.npz" if log_path is not None else None
        self.history: dict[str, list[Any]] = {key: [] for key in self.history_keys()}
        self.next_eval = eval_freq
        self.total_timesteps = total_timesteps

    def history_keys(self) -> list[str]:
        """The arrays of ``evaluations.npz``."""
        keys = ["timesteps", "eval_wall_s"]
        for protocol in self.protocols:
            prefix = PROTOCOL_PREFIX[protocol]
            keys += [f"{prefix}results", f"{prefix}ep_lengths", f"{prefix}successes"]
        return keys

    # ------------------------------------------------------------------ state (for checkpoints)
    def state(self) -> dict[str, Any]:
        """What a checkpoint needs to continue this callback: the history and the next evaluation step."""
        return {"history": {k: [np.asarray(v) for v in vs] for k, vs in self.history.items()}, "next_eval": self.next_eval}

    def load_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state`."""
        missing = set(self.history_keys()) - set(state["history"])
        if missing:
            raise ValueError(
                f"the checkpoint's evaluation history has no {sorted(missing)}: it was evaluated with other protocols "
                f"than {self.protocols}; resume it with the protocols of its config.json."
            )
        self.history = {k: list(vs) for k, vs in state["history"].items()}
        self.next_eval = int(state["next_eval"])
        self._write()

    # ------------------------------------------------------------------ SB3 hooks
    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.eval_freq
        return True

    def _on_training_end(self) -> None:
        # the final evaluation, unless one just ran at this step or the run stopped before its budget
        if self.total_timesteps is not None and self.num_timesteps < self.total_timesteps:
            return
        if not self.history["timesteps"] or self.history["timesteps"][-1] != self.num_timesteps:
            self.evaluate()

    # ------------------------------------------------------------------ evaluation
    @property
    def n_evaluations(self) -> int:
        """Evaluations done so far."""
        return len(self.history["timesteps"])

    def evaluate(self) -> dict[str, float]:
        """Run one evaluation now, record it and write ``evaluations.npz``; returns the mean figures."""
        start = time.perf_counter()
        seed = self.seed + self.n_evaluations * EVAL_SEED_STRIDE
        summary: dict[str, float] = {}
        for protocol in self.protocols:
            with acting_on_prior_mean(self.model) if protocol == "prior_mean" else contextlib.nullcontext():
                returns, lengths, successes = evaluate_episodes(self.model, self.eval_env, seed, protocol != "epsilon")
            prefix = PROTOCOL_PREFIX[protocol]
            self.history[f"{prefix}results"].append(returns)
            self.history[f"{prefix}ep_lengths"].append(lengths)
            self.history[f"{prefix}successes"].append(successes)
            summary[f"{protocol}_return"] = float(np.mean(returns))
            summary[f"{protocol}_success"] = float(np.mean(successes))
            self.logger.record(f"eval/{protocol}_mean_reward", float(np.mean(returns)))
            self.logger.record(f"eval/{protocol}_success_rate", float(np.mean(successes)))
        self.history["timesteps"].append(self.num_timesteps)
        self.history["eval_wall_s"].append(time.perf_counter() - start)
        self._write()
        if self.verbose:
            figures = ", ".join(f"{k} {v:.3f}" for k, v in summary.items())
            print(f"eval at {self.num_timesteps} steps: {figures}")
        return summary

    def _write(self) -> None:
        if self.log_path is None:
            return
        arrays = {k: np.asarray(v) for k, v in self.history.items()}
        tmp = self.log_path.with_name(self.log_path.stem + ".tmp.npz")
        np.savez(tmp, **arrays)  # type: ignore[arg-type]
        tmp.replace(self.log_path)  # a reader never sees a half-written file

    # ------------------------------------------------------------------ summaries
    def mean_curve(self, key: str) -> list[float]:
        """The per-evaluation mean of ``key`` (e.g. ``"results"``, ``"eps_successes"``)."""
        return [float(np.mean(v)) for v in self.history.get(key, [])]
