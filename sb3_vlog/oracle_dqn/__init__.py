from sb3_vlog.oracle_dqn.oracle_dqn import OracleDQN
from sb3_vlog.oracle_dqn.policies import OraclePolicy
from sb3_vlog.registry import MethodSpec, register_method

register_method("oracle", MethodSpec(OracleDQN))

__all__ = ["OracleDQN", "OraclePolicy"]
