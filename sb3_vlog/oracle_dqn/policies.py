"""The Oracle method's policy: the Baseline network on executor + oracle keys, in training and when acting."""

from __future__ import annotations

from typing import Any

from sb3_vlog.common.policies import DeterministicQPolicy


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
