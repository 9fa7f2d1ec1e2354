"""VLOG on QR-DQN: the same latent machinery as VLOGDQN with a quantile decoder and sb3-contrib's quantile Huber loss."""

from sb3_vlog.qrdqn.policies import MultiInputPolicy, QuantileDuelingDecoder, VLOGQRPolicy, VLOGQuantileNetwork
from sb3_vlog.qrdqn.vlog_qrdqn import VLOGQRDQN, quantile_double_dqn_target
from sb3_vlog.registry import MethodSpec, register_method

register_method("vlog-qrdqn", MethodSpec(VLOGQRDQN, vlog=True))

__all__ = [
    "VLOGQRDQN",
    "MultiInputPolicy",
    "QuantileDuelingDecoder",
    "VLOGQRPolicy",
    "VLOGQuantileNetwork",
    "quantile_double_dqn_target",
]
