from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.baseline.policies import BaselinePolicy, OraclePolicy, SuphxPolicy

__all__ = ["BaselineDQN", "BaselinePolicy", "OraclePolicy", "SuphxPolicy"]
