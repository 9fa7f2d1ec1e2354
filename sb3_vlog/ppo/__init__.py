"""Asymmetric actor-critic PPO on the oracle contract: the critic reads the oracle keys, the actor does not."""

from sb3_vlog.ppo.asymmetric_ppo import AsymmetricOnPolicyMixin, AsymmetricPPO, MaskableAsymmetricPPO
from sb3_vlog.ppo.policies import (
    AsymmetricActorCriticPolicy,
    AsymmetricFeaturesMixin,
    AsymmetricMlpExtractor,
    MaskableAsymmetricActorCriticPolicy,
    MaskableMultiInputPolicy,
    MultiInputPolicy,
)
from sb3_vlog.registry import MethodSpec, register_method

register_method("asym-ppo", MethodSpec(AsymmetricPPO, replay_buffer=False))
register_method("asym-ppo-masked", MethodSpec(MaskableAsymmetricPPO, replay_buffer=False))

__all__ = [
    "AsymmetricActorCriticPolicy",
    "AsymmetricFeaturesMixin",
    "AsymmetricMlpExtractor",
    "AsymmetricOnPolicyMixin",
    "AsymmetricPPO",
    "MaskableAsymmetricActorCriticPolicy",
    "MaskableAsymmetricPPO",
    "MaskableMultiInputPolicy",
    "MultiInputPolicy",
]
