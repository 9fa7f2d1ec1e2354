"""The Suphx-style policy: the Baseline network on the executor keys and the gated oracle keys."""

from __future__ import annotations

import torch as th
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_vlog.common.masking import apply_action_mask
from sb3_vlog.common.policies import DeterministicQPolicy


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
