"""A continuous-control task with an oracle: a point mass steered to a fixed goal through a noisy sensor.

A point mass moves in the plane, ``x_{t+1} = x_t + dt * v_{t+1}`` with
``v_{t+1} = (1 - damping * dt) * v_t + dt * max_accel * a_t`` and the action ``a_t`` in
``[-1, 1]^2`` (an acceleration). Each episode starts at rest at a uniformly random point of the
square ``[-1, 1]^2`` and lasts ``episode_length`` steps (then it is truncated). The reward is
``-|x_t - goal|`` at every step (the goal is fixed, the origin by default); ``info["is_success"]``
says whether the mass is within ``success_radius`` of the goal at the last step.

- The executor sees the position through a heavily noisy sensor, ``x_t + N(0, obs_noise^2)`` per
  axis (and no velocity). That is enough to act: the mass's inertia averages the noisy commands,
  so steering towards the sensed goal direction brings the mass to the goal and keeps it there.
- The oracle sees the true position and velocity, which a critic needs to tell how good a state is
  (a value estimated from one noisy reading is far off, and so are the advantages computed from it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class NoisyPointMassEnv(gym.Env):
    """
    The noisy point mass (see the module docstring).

    :param obs_noise: standard deviation of the executor's position sensor noise, per axis
    :param goal: the fixed goal position (2 values)
    :param episode_length: steps before truncation
    :param dt: time step
    :param damping: velocity damping rate (per unit time)
    :param max_accel: acceleration of a full action
    :param success_radius: distance to the goal under which the last step counts as a success
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        obs_noise: float = 0.5,
        goal: tuple[float, float] = (0.0, 0.0),
        episode_length: int = 50,
        dt: float = 0.1,
        damping: float = 2.0,
        max_accel: float = 10.0,
        success_radius: float = 0.2,
    ) -> None:
        if obs_noise < 0:
            raise ValueError(f"obs_noise must be >= 0, got {obs_noise}.")
        if episode_length < 1 or dt <= 0 or damping < 0 or max_accel <= 0 or success_radius <= 0:
            raise ValueError(
                "need episode_length >= 1, dt > 0, damping >= 0, max_accel > 0 and success_radius > 0, got "
                f"{episode_length}, {dt}, {damping}, {max_accel}, {success_radius}."
            )
        self.obs_noise = float(obs_noise)
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2)
        self.episode_length = episode_length
        self.dt = float(dt)
        self.damping = float(damping)
        self.max_accel = float(max_accel)
        self.success_radius = float(success_radius)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (2,), np.float32),
                "oracle": spaces.Box(-np.inf, np.inf, (4,), np.float32),
            }
        )
        self.action_space: spaces.Box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._position = np.zeros(2)
        self._velocity = np.zeros(2)
        self._t = 0

    @property
    def distance(self) -> float:
        """The current distance to the goal."""
        return float(np.linalg.norm(self._position - self.goal))

    def _obs(self) -> dict[str, np.ndarray]:
        noisy = self._position + self.np_random.normal(0.0, self.obs_noise, 2)
        return {
            "observation": noisy.astype(np.float32),
            "oracle": np.concatenate([self._position, self._velocity]).astype(np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._position = self.np_random.uniform(-1.0, 1.0, 2)
        self._velocity = np.zeros(2)
        self._t = 0
        return self._obs(), {"distance": self.distance}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self._velocity = (1.0 - self.damping * self.dt) * self._velocity + self.dt * self.max_accel * a
        self._position = self._position + self.dt * self._velocity
        self._t += 1
        distance = self.distance
        truncated = self._t >= self.episode_length
        info: dict[str, Any] = {"distance": distance}
        if truncated:
            info["is_success"] = distance < self.success_radius
        return self._obs(), -distance, False, truncated, info
