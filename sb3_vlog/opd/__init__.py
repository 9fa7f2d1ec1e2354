from sb3_vlog.opd.opd import OPDDQN

__all__ = ["OPDDQN"]
