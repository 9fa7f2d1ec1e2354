from sb3_vlog.suphx.suphx import SuphxDQN, oracle_keep_probability

__all__ = ["SuphxDQN", "oracle_keep_probability"]
