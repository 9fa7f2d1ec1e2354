from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.baseline.policies import _MOVED, BaselinePolicy
from sb3_vlog.common.deprecation import renamed_attributes
from sb3_vlog.registry import MethodSpec, register_method

register_method("baseline", MethodSpec(BaselineDQN))


__getattr__ = renamed_attributes(__name__, _MOVED, globals())  # the policies that moved out of baseline.policies

__all__ = ["BaselineDQN", "BaselinePolicy"]
