from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.baseline.policies import BaselinePolicy
from sb3_vlog.registry import MethodSpec, register_method

register_method("baseline", MethodSpec(BaselineDQN))


__all__ = ["BaselineDQN", "BaselinePolicy"]
