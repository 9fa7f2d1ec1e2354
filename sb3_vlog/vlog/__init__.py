from sb3_vlog.vlog.policies import MultiInputPolicy, VLOGPolicy
from sb3_vlog.vlog.vlog import VLOGDQN

__all__ = ["VLOGDQN", "MultiInputPolicy", "VLOGPolicy"]
