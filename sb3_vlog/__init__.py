"""sb3_vlog: Variational Latent Oracle Guiding (VLOG) for Stable-Baselines3."""

from sb3_vlog.baseline import BaselineDQN
from sb3_vlog.common.oracle import OracleObservationWrapper
from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder
from sb3_vlog.opd import OPDDQN
from sb3_vlog.oracle_dqn import OracleDQN
from sb3_vlog.ppo import AsymmetricPPO, MaskableAsymmetricPPO
from sb3_vlog.qrdqn import VLOGQRDQN
from sb3_vlog.registry import paper_policy_kwargs
from sb3_vlog.suphx import SuphxDQN
from sb3_vlog.version import __version__
from sb3_vlog.vlog import VLOGDQN

__all__ = [
    "OPDDQN",
    "VLOGDQN",
    "VLOGQRDQN",
    "AsymmetricPPO",
    "BaselineDQN",
    "MLPEncoder",
    "MahjongCNN",
    "MaskableAsymmetricPPO",
    "MinAtarCNN",
    "OracleDQN",
    "OracleObservationWrapper",
    "SuphxDQN",
    "__version__",
    "paper_policy_kwargs",
]
