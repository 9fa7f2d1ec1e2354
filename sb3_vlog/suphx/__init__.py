from sb3_vlog.registry import MethodSpec, register_method
from sb3_vlog.suphx.policies import SuphxPolicy
from sb3_vlog.suphx.suphx import SuphxDQN, oracle_keep_probability

register_method("suphx", MethodSpec(SuphxDQN))

__all__ = ["SuphxDQN", "SuphxPolicy", "oracle_keep_probability"]
