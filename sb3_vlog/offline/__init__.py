"""Offline training of sb3_vlog's methods from a fixed dataset: CQL and behaviour cloning (paper Sec. 5.3).

The same algorithm objects as online (``VLOGDQN``, ``BaselineDQN``, ...), built from a dataset's
spaces; each method's ``value_terms`` gives Q, the TD target and its regularizer, the offline
objectives add the CQL term or replace the TD loss by a cross-entropy. See ``docs/mahjong.md``.
"""

from sb3_vlog.offline.accuracy import AccuracyReport, evaluate_accuracy, format_accuracy
from sb3_vlog.offline.models import (
    OFFLINE_HYPERPARAMS,
    load_arena_player,
    load_model,
    make_offline_model,
    offline_hyperparams,
)
from sb3_vlog.offline.objectives import BCObjective, CQLObjective, OfflineObjective, cql_term, make_objective
from sb3_vlog.offline.run import resume_offline, run_offline
from sb3_vlog.offline.trainer import OfflineTrainer, OfflineTrainResult, train_offline

__all__ = [
    "OFFLINE_HYPERPARAMS",
    "AccuracyReport",
    "BCObjective",
    "CQLObjective",
    "OfflineObjective",
    "OfflineTrainResult",
    "OfflineTrainer",
    "cql_term",
    "evaluate_accuracy",
    "format_accuracy",
    "load_arena_player",
    "load_model",
    "make_objective",
    "make_offline_model",
    "offline_hyperparams",
    "resume_offline",
    "run_offline",
    "train_offline",
]
