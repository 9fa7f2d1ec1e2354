"""Offline objectives on top of a method's :meth:`~sb3_vlog.common.base.GuidedDQNBase.value_terms`.

Each method gives, for a minibatch, its Q-values (with gradient), its TD target and its
regularizer (VLOG: ``beta * KL``; OPD: ``mu * distillation``; others 0). An objective turns these
into the offline loss, so the methods' own update rules are not copied here:

- :class:`CQLObjective` (paper App. B.1.2): the method's TD loss plus the conservative term
  ``alpha * mean_batch(logsumexp_a' Q(z(x_hat), a') - Q(z(x_hat), a_data))``;
- :class:`BCObjective` (paper Sec. 5.3, App. C.3): behaviour cloning, the decoder's outputs used as
  action logits, ``cross_entropy(logits, a_data) + regularizer / |A|`` (the authors divide VLOG's
  KL by the number of actions).
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import torch as th
import torch.nn.functional as F

from sb3_vlog.common.base import GuidedDQNBase, ValueTerms
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.masking import apply_action_mask

ActionSet = Literal["all", "legal"]
ACTION_SETS: tuple[str, ...] = ("all", "legal")


class ObjectiveOutput(NamedTuple):
    """
    The loss of one gradient step and what went into it.

    :param loss: the scalar to minimise
    :param terms: the method's :class:`~sb3_vlog.common.base.ValueTerms` (handed to
        ``_after_gradient_step``, where VLOG steps beta)
    :param logs: scalar tensors to log under ``train/<name>``
    """

    loss: th.Tensor
    terms: ValueTerms
    logs: dict[str, th.Tensor]


def _legal_masks(data: OracleReplayBufferSamples, what: str) -> th.Tensor:
    masks = getattr(data, "action_masks", None)
    if masks is None:
        raise ValueError(
            f"{what} over legal actions needs the batch's action masks (data.action_masks), which this batch has not; "
            "sample from a sb3_vlog.mahjong.MahjongDataset or use the 'all' action set."
        )
    taken_legal = masks.gather(1, data.actions.long())
    if not bool(taken_legal.all()):
        raise ValueError(f"{int((~taken_legal).sum())} records of the batch took an action outside their legal mask.")
    return masks


def cql_term(q_values: th.Tensor, actions: th.Tensor, action_masks: th.Tensor | None = None) -> th.Tensor:
    """
    The conservative Q-learning term ``mean_batch(logsumexp_a' Q(., a') - Q(., a))`` (Kumar et al., 2020).

    :param q_values: Q for every action, (batch, n_actions)
    :param actions: the dataset's actions, (batch, 1)
    :param action_masks: restrict the logsumexp to these actions (batch, n_actions) bool;
        ``None`` takes it over all actions (as the VLOG authors)
    :return: the scalar term (without the ``alpha`` factor)
    """
    q = apply_action_mask(q_values, action_masks)
    return (th.logsumexp(q, dim=1, keepdim=True) - q_values.gather(1, actions.long())).mean()


class OfflineObjective:
    """An offline loss: ``objective(model, data)`` returns an :class:`ObjectiveOutput`."""

    name: str = ""

    def check_model(self, model: GuidedDQNBase) -> None:
        """
        Raise a ``ValueError`` when the objective does not apply to ``model``: the objectives add
        their terms to one Q-value per action, so a method with its own (distributional) value
        loss, such as VLOGQRDQN's quantiles, is refused.
        """
        if type(model).value_loss is not GuidedDQNBase.value_loss:
            raise ValueError(
                f"the offline {self.name} objective needs one Q-value per action; {type(model).__name__} regresses a "
                "value distribution (its own value_loss). Train vlog, vlog-no-oracle, baseline, oracle, suphx or opd offline."
            )

    def __call__(self, model: GuidedDQNBase, data: OracleReplayBufferSamples) -> ObjectiveOutput:
        raise NotImplementedError

    def params(self) -> dict[str, Any]:
        """The objective's settings (for the run's config)."""
        return {}


class CQLObjective(OfflineObjective):
    """
    Q-learning with the CQL term (paper App. B.1.2):

    ``L = mean 0.5 * (Q[a] - y)^2 + regularizer + alpha * mean(logsumexp_a' Q[a'] - Q[a])``

    where ``Q``, ``y`` and the regularizer are the method's
    (:meth:`~sb3_vlog.common.base.GuidedDQNBase.value_terms`): for VLOG, Q from posterior samples,
    the double-DQN target and ``beta * KL``.

    :param alpha: weight of the CQL term (1, the paper)
    :param logsumexp_over: ``"all"`` takes the logsumexp over all actions, legal or not, as the
        authors; ``"legal"`` only over the record's legal actions
    """

    name = "cql"

    def __init__(self, alpha: float = 1.0, logsumexp_over: ActionSet = "all") -> None:
        if not alpha >= 0:
            raise ValueError(f"cql_alpha must be >= 0, got {alpha}.")
        if logsumexp_over not in ACTION_SETS:
            raise ValueError(f"cql_logsumexp_over must be one of {ACTION_SETS}, got {logsumexp_over!r}.")
        self.alpha = float(alpha)
        self.logsumexp_over = logsumexp_over

    def __call__(self, model: GuidedDQNBase, data: OracleReplayBufferSamples) -> ObjectiveOutput:
        terms = model.value_terms(data, with_target=True)
        assert terms.target is not None
        q_loss = model.value_loss(terms, data)  # the method's own regression: mean_batch 0.5 * (Q[a] - y)^2
        q_taken = terms.q_values.gather(1, data.actions.long())
        masks = _legal_masks(data, "the CQL logsumexp") if self.logsumexp_over == "legal" else None
        cql = cql_term(terms.q_values, data.actions, masks)
        loss = q_loss + terms.regularizer + self.alpha * cql  # J_VLOG + J_CQL (App. B.1.2)
        return ObjectiveOutput(loss, terms, {"q_loss": q_loss, "cql_term": cql, "q_taken": q_taken.mean(), **terms.logs})

    def params(self) -> dict[str, Any]:
        return {"cql_alpha": self.alpha, "cql_logsumexp_over": self.logsumexp_over}


class BCObjective(OfflineObjective):
    """
    Behaviour cloning (paper Sec. 5.3, App. C.3): the decoder's outputs are action logits and

    ``L = cross_entropy(logits, a_data) + regularizer / |A|``

    (VLOG: ``beta * KL / |A|``; the logits come from posterior samples, acting uses the prior).
    The dueling head's state value and mean advantage add the same amount to every logit, which
    the softmax ignores, so the same decoder serves as a classifier.

    :param logits_over: ``"legal"`` (default) masks the illegal actions out of the softmax, so the
        classifier spends nothing on learning the rules (acting is masked anyway); ``"all"``
        takes the softmax over all actions
    """

    name = "bc"

    def __init__(self, logits_over: ActionSet = "legal") -> None:
        if logits_over not in ACTION_SETS:
            raise ValueError(f"bc_logits_over must be one of {ACTION_SETS}, got {logits_over!r}.")
        self.logits_over = logits_over

    def check_model(self, model: GuidedDQNBase) -> None:
        from sb3_vlog.opd import OPDDQN

        super().check_model(model)
        if isinstance(model, OPDDQN):
            raise ValueError(
                "behaviour cloning is not defined for the OPD-style method: with demonstrations as the teacher it is "
                "the Baseline (paper Sec. 5.3). Train opd with --objective cql, or baseline with --objective bc."
            )

    def __call__(self, model: GuidedDQNBase, data: OracleReplayBufferSamples) -> ObjectiveOutput:
        n_actions = int(model.action_space.n)  # type: ignore[attr-defined]
        terms = model.value_terms(data, with_target=False, regularizer_scale=1.0 / n_actions)
        masks = _legal_masks(data, "the BC softmax") if self.logits_over == "legal" else None
        logits = apply_action_mask(terms.q_values, masks)
        bc_loss = F.cross_entropy(logits, data.actions.reshape(-1).long())
        loss = bc_loss + terms.regularizer
        with th.no_grad():
            agreement = (logits.argmax(dim=1) == data.actions.reshape(-1)).float().mean()
        return ObjectiveOutput(loss, terms, {"bc_loss": bc_loss, "train_accuracy": agreement, **terms.logs})

    def params(self) -> dict[str, Any]:
        return {"bc_logits_over": self.logits_over}


OBJECTIVES: dict[str, type[OfflineObjective]] = {"cql": CQLObjective, "bc": BCObjective}
OBJECTIVE_KEYS: dict[str, dict[str, str]] = {
    "cql": {"cql_alpha": "alpha", "cql_logsumexp_over": "logsumexp_over"},
    "bc": {"bc_logits_over": "logits_over"},
}
"""Per objective, the ``--hp`` keys it takes and the constructor argument each sets."""


def make_objective(name: str, **params: Any) -> OfflineObjective:
    """
    An objective by name.

    :param name: ``"cql"`` or ``"bc"``
    :param params: its settings by their ``--hp`` names (``cql_alpha``, ``cql_logsumexp_over``, ``bc_logits_over``)
    :raises ValueError: for an unknown name or a setting of another objective
    """
    if name not in OBJECTIVES:
        raise ValueError(f"unknown offline objective {name!r}; choose one of {sorted(OBJECTIVES)}.")
    keys = OBJECTIVE_KEYS[name]
    unknown = sorted(set(params) - set(keys))
    if unknown:
        raise ValueError(f"objective {name!r} takes {sorted(keys) or 'no settings'}, not {unknown}.")
    return OBJECTIVES[name](**{keys[k]: v for k, v in params.items()})
