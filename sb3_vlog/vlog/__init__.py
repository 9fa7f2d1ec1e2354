from sb3_vlog.registry import MethodSpec, register_method
from sb3_vlog.vlog.policies import MultiInputPolicy, VLOGPolicy
from sb3_vlog.vlog.vlog import VLOGDQN

register_method("vlog", MethodSpec(VLOGDQN, vlog=True))
register_method("vlog-no-oracle", MethodSpec(VLOGDQN, {"posterior_input": "executor"}, vlog=True))

__all__ = ["VLOGDQN", "MultiInputPolicy", "VLOGPolicy"]
