"""A small oracle-guided task for tests, examples and the quick-start: the oracle-hint bandit.

Each episode is one decision. A context c (one of ``n_contexts``) is drawn; the executor sees it
as a one-hot vector with Gaussian noise; one action ``key[c]`` is right (reward 1, else 0, plus
optional Gaussian noise of scale ``reward_noise``). The oracle observation is the one-hot of the
right action: a hint that exists in training only.

Why the oracle matters here: from rewards alone a learner gets one bit per sample, for the taken
action only, so it must try about half of the actions in every context. VLOG's posterior learns the
single rule "the hinted action is right" from all contexts at once, and its prior learns to
predict the hint from the context through the KL term at every visit, whatever action was taken.
With the defaults (64 contexts, 8 actions) VLOG acts right in over 90% of the contexts after about
1,000 steps, while the no-oracle ablation is near 50-60%.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class OracleHintBandit(gym.Env):
    """
    The oracle-hint bandit (see the module docstring).

    :param n_contexts: number of contexts
    :param n_actions: number of actions
    :param obs_noise: standard deviation of the Gaussian noise on the executor's one-hot context
    :param reward_noise: standard deviation of the Gaussian noise on the reward
    :param key_seed: seed of the fixed context -> right action table
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        n_contexts: int = 64,
        n_actions: int = 8,
        obs_noise: float = 0.1,
        reward_noise: float = 0.0,
        key_seed: int = 0,
    ) -> None:
        if n_contexts < 1 or n_actions < 2:
            raise ValueError(f"need n_contexts >= 1 and n_actions >= 2, got {n_contexts} and {n_actions}.")
        if obs_noise < 0 or reward_noise < 0:
            raise ValueError(f"noise scales must be >= 0, got obs_noise={obs_noise}, reward_noise={reward_noise}.")
        self.n_contexts = n_contexts
        self.obs_noise = obs_noise
        self.reward_noise = reward_noise
        self.key = np.random.default_rng(key_seed).integers(n_actions, size=n_contexts)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (n_contexts,), np.float32),
                "oracle": spaces.Box(0.0, 1.0, (n_actions,), np.float32),
            }
        )
        self.action_space: spaces.Discrete = spaces.Discrete(n_actions)
        self._context = 0

    def _obs(self) -> dict[str, np.ndarray]:
        executor = np.zeros(self.n_contexts, np.float32)
        executor[self._context] = 1.0
        executor += self.np_random.normal(0.0, self.obs_noise, self.n_contexts).astype(np.float32)
        oracle = np.zeros(int(self.action_space.n), np.float32)
        oracle[self.key[self._context]] = 1.0
        return {"observation": executor, "oracle": oracle}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._context = int(self.np_random.integers(self.n_contexts))
        return self._obs(), {"context": self._context}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        correct = int(action) == int(self.key[self._context])
        reward = float(correct)
        if self.reward_noise > 0:
            reward += float(self.np_random.normal(0.0, self.reward_noise))
        info = {"context": self._context, "is_success": correct}
        return self._obs(), reward, True, False, info


class MaskedHintEnv(gym.Env):
    """
    A toy task with action masks: each step a random non-empty subset of the actions is valid.

    The executor sees the valid set (as a 0/1 vector); the oracle holds the one-hot of the valid
    action that pays (reward 1, else 0). An episode lasts ``episode_length`` steps and then is
    truncated. Choosing an invalid action raises a ``ValueError``, so a run that completes never
    sent one. ``action_masks()`` follows sb3-contrib's convention and every ``info`` carries the
    mask of the returned observation as ``info["action_mask"]``.

    :param n_actions: number of actions
    :param episode_length: steps before truncation
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, n_actions: int = 5, episode_length: int = 10) -> None:
        if n_actions < 2 or episode_length < 1:
            raise ValueError(f"need n_actions >= 2 and episode_length >= 1, got {n_actions} and {episode_length}.")
        self.episode_length = episode_length
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(0.0, 1.0, (n_actions,), np.float32),
                "oracle": spaces.Box(0.0, 1.0, (n_actions,), np.float32),
            }
        )
        self.action_space: spaces.Discrete = spaces.Discrete(n_actions)
        self._mask = np.ones(n_actions, dtype=bool)
        self._best = 0
        self._t = 0

    def _draw(self) -> dict[str, np.ndarray]:
        n = int(self.action_space.n)
        self._mask = self.np_random.random(n) < 0.5
        if not self._mask.any():
            self._mask[self.np_random.integers(n)] = True
        valid = np.flatnonzero(self._mask)
        self._best = int(valid[self.np_random.integers(len(valid))])
        oracle = np.zeros(n, np.float32)
        oracle[self._best] = 1.0
        return {"observation": self._mask.astype(np.float32), "oracle": oracle}

    def action_masks(self) -> np.ndarray:
        """The valid actions of the current state."""
        return self._mask.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._t = 0
        obs = self._draw()
        return obs, {"action_mask": self.action_masks()}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        action = int(action)
        if not self._mask[action]:
            raise ValueError(f"invalid action {action}: valid actions are {np.flatnonzero(self._mask).tolist()}")
        reward = float(action == self._best)
        self._t += 1
        obs = self._draw()
        return obs, reward, False, self._t >= self.episode_length, {"action_mask": self.action_masks()}
