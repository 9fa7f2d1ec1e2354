"""OPDDQN: oracle policy distillation from a frozen OracleDQN teacher (the OPD-style method)."""

from __future__ import annotations

import copy
import os
from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.common.base import ValueTerms, document_hyperparameters
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.guards import check_range
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS
from sb3_vlog.common.policies import DeterministicQNetwork, DeterministicQPolicy
from sb3_vlog.opd.policies import OPDPolicy
from sb3_vlog.oracle_dqn import OracleDQN

TeacherLike = OracleDQN | str | os.PathLike


@document_hyperparameters
class OPDDQN(BaselineDQN):
    """
    The OPD-style method (Sec. 5.2, App. A): a Baseline student (executor keys only) trained with

    ``L = L_TD + mu * mean_batch 0.5 * (Q_student(x)[a] - Q_teacher(x_hat)[a])^2``

    on the taken action, where the teacher is a trained :class:`~sb3_vlog.OracleDQN`, frozen.

    The teacher is given as a model or as the path of a saved one. A path is saved with the
    student and reloaded when training resumes; a model is not saved with it (use
    :meth:`set_teacher` after loading to train on). Acting never needs the teacher.

    :param policy: ``"MultiInputPolicy"`` or a policy class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param teacher: the frozen teacher: an ``OracleDQN`` or the path of a saved one
    :param mu: weight of the distillation term (10 for Maze and MinAtar, 0.01 for Mahjong)
    {hyperparameters}
    :param _init_setup_model: whether to build the networks at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": OPDPolicy}  # type: ignore[assignment]
    legacy_policy_module = "sb3_vlog.baseline.policies"  # where the policy lived before it had its own policies.py

    def __init__(
        self,
        policy: str | type[OPDPolicy],
        env: GymEnv | str,
        teacher: TeacherLike | None = None,
        mu: float = 10.0,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 50_000,
        batch_size: int = 128,
        tau: float = 1.0,
        gamma: float = 0.995,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 4_000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.1,
        exploration_final_eps: float = 0.1,
        max_grad_norm: float | None = None,
        oracle_keys: str | tuple[str, ...] | list[str] = DEFAULT_ORACLE_KEYS,
        precision: str = "fp32",
        flush_denormal: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_range("mu", mu, 0.0, float("inf"), type(self).__name__, hint="It is the weight of the distillation term.")
        self.mu = mu
        self.teacher_path: str | None = None
        self.teacher_net: DeterministicQNetwork | None = None
        self._pending_teacher = teacher
        super().__init__(
            policy,
            env,
            _init_setup_model=_init_setup_model,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            oracle_keys=oracle_keys,
            precision=precision,
            flush_denormal=flush_denormal,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        if self._pending_teacher is not None:  # given to the constructor, set once the networks exist
            self.set_teacher(self._pending_teacher)

    def set_teacher(self, teacher: TeacherLike) -> None:
        """
        Use ``teacher`` (an ``OracleDQN`` or a path to one) as the frozen teacher. The student
        keeps a frozen copy of the teacher's network: the model passed in is left as it was.

        :raises ValueError: if it is not an OracleDQN, or its spaces or oracle keys differ from the student's
        """
        if isinstance(teacher, str | os.PathLike):
            self.teacher_path = os.fspath(teacher)
            teacher = OracleDQN.load(self.teacher_path, device=self.device)
        if not isinstance(teacher, OracleDQN):
            raise ValueError(
                f"the OPD teacher must be an OracleDQN (or the path of a saved one), got {type(teacher).__name__}."
            )
        if teacher.action_space != self.action_space:
            raise ValueError(f"teacher action space {teacher.action_space} differs from the student's {self.action_space}.")
        if teacher.observation_space != self.observation_space or tuple(teacher.oracle_keys) != tuple(self.oracle_keys):
            raise ValueError(
                "the teacher was trained on another observation space or oracle keys: "
                f"teacher {teacher.observation_space} / {teacher.oracle_keys}, "
                f"student {self.observation_space} / {self.oracle_keys}."
            )
        net = copy.deepcopy(teacher.q_net).to(self.device)
        net.set_training_mode(False)
        net.requires_grad_(False)
        self.teacher_net = net
        self._pending_teacher = None

    def _ensure_teacher(self) -> DeterministicQNetwork:
        if self.teacher_net is None:
            if self.teacher_path is None:
                raise ValueError(
                    "OPDDQN has no teacher to distil from: pass teacher=<OracleDQN or path> or call model.set_teacher(...)."
                )
            self.set_teacher(self.teacher_path)
        assert self.teacher_net is not None
        return self.teacher_net

    def value_terms(
        self, data: OracleReplayBufferSamples, with_target: bool = True, regularizer_scale: float = 1.0
    ) -> ValueTerms:
        terms = super().value_terms(data, with_target)
        teacher = self._ensure_teacher()
        with th.no_grad():
            q_teacher = teacher.q_values(data.observations).gather(1, data.actions.long())  # Q_teacher(x_hat)[a]
        q_student = terms.q_values.gather(1, data.actions.long())  # Q_student(x)[a]
        distill = 0.5 * (q_student - q_teacher).pow(2).mean()
        return terms._replace(regularizer=regularizer_scale * self.mu * distill, logs={"distill_loss": distill})

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "teacher_net", "_pending_teacher"]
