"""sb3_vlog: Variational Latent Oracle Guiding (VLOG) for Stable-Baselines3."""

from sb3_vlog.common.oracle import OracleObservationWrapper
from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder
from sb3_vlog.version import __version__
from sb3_vlog.vlog import VLOGDQN

__all__ = [
    "MLPEncoder",
    "MahjongCNN",
    "MinAtarCNN",
    "OracleObservationWrapper",
    "VLOGDQN",
    "__version__",
]
