from sb3_vlog.oracle_dqn.oracle_dqn import OracleDQN

__all__ = ["OracleDQN"]
