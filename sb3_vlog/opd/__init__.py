from sb3_vlog.opd.opd import OPDDQN
from sb3_vlog.opd.policies import OPDPolicy
from sb3_vlog.registry import MethodSpec, register_method

register_method("opd", MethodSpec(OPDDQN, needs_teacher=True))

__all__ = ["OPDDQN", "OPDPolicy"]
