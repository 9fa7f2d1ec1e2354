"""Policies of the comparison methods: one deterministic network, differing only in what it reads."""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_vlog.common.masking import apply_action_mask
from sb3_vlog.common.policies import DeterministicQPolicy


class BaselinePolicy(DeterministicQPolicy):
    """The Baseline: executor keys only (App. A). Arguments as :class:`~sb3_vlog.common.policies.GuidedQPolicy`."""


class OraclePolicy(DeterministicQPolicy):
    """
    The "cheating" Oracle: the Baseline network fed executor + oracle keys, in training and when
    acting. ``predict`` therefore needs the oracle keys and says so when they are missing.
    """

    @property
    def input_keys(self) -> tuple[str, ...]:
        return self.split.all_keys

    @property
    def acting_keys(self) -> tuple[str, ...]:
        return self.split.all_keys

    def acting_observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if isinstance(observation, dict) and not self.split.has_oracle(observation):
            raise ValueError(
                f"{type(self).__name__} acts on the oracle observation (the 'cheating' Oracle method): predict needs "
                f"the keys {list(self.split.all_keys)}, got {list(observation.keys())}. Use VLOGDQN or BaselineDQN "
                "for agents that act without the oracle."
            )
        return super().acting_observation(observation)


class SuphxPolicy(DeterministicQPolicy):
    """
    The Suphx-style network: the Baseline network fed ``concat(x, delta * o)``, where ``o`` is the
    oracle part and ``delta`` an element-wise Bernoulli gate set by the algorithm in training.
    ``predict`` never reads the oracle: it feeds zeros in its place.
    """

    @property
    def input_keys(self) -> tuple[str, ...]:
        return self.split.all_keys

    @property
    def gated_keys(self) -> tuple[str, ...]:
        return self.split.oracle_keys

    oracle_keep_prob: float | None = None
    """Set by :class:`~sb3_vlog.SuphxDQN` during rollouts: act on the oracle gated with this keep probability."""

    @property
    def acting_keys(self) -> tuple[str, ...]:
        return self.split.executor_keys if self.oracle_keep_prob is None else self.split.all_keys

    def _predict(self, obs: PyTorchObs, deterministic: bool = True, action_masks: th.Tensor | None = None) -> th.Tensor:
        gates = None
        if self.oracle_keep_prob is not None:
            assert isinstance(obs, dict)
            gates = {
                k: th.bernoulli(th.full(obs[k].shape, self.oracle_keep_prob, device=self.device)) for k in self.gated_keys
            }
        q_values = apply_action_mask(self.q_net.q_values(obs, gates), action_masks)
        return q_values.argmax(dim=1).reshape(-1)
