from typing import Any

from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.baseline.policies import BaselinePolicy
from sb3_vlog.registry import MethodSpec, register_method

register_method("baseline", MethodSpec(BaselineDQN))


def __getattr__(name: str) -> Any:
    """``OraclePolicy`` and ``SuphxPolicy`` moved to their methods' packages (deprecated here)."""
    from sb3_vlog.baseline import policies

    if name in policies._MOVED:
        return getattr(policies, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["BaselineDQN", "BaselinePolicy"]
