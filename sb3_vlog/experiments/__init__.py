"""Reproducible experiments: one run (method x env x seed) with the paper's defaults, and plots of many runs."""

from sb3_vlog.experiments.runner import ExperimentResult, build_model, run_experiment
from sb3_vlog.registry import METHODS, MethodSpec, env_defaults, method_names, register_method

__all__ = [
    "METHODS",
    "ExperimentResult",
    "MethodSpec",
    "build_model",
    "env_defaults",
    "method_names",
    "register_method",
    "run_experiment",
]
