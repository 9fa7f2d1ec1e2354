"""The training objective on held-out records: the validation loss of an offline model.

The same objective as the gradient steps (:class:`~sb3_vlog.offline.CQLObjective`: the method's
TD loss, regularizer and CQL term; :class:`~sb3_vlog.offline.BCObjective`: the cross-entropy and
the regularizer over the number of actions), computed on every record of a split in order, without augmentation and
without gradients, in the model's precision. Its figures are record-weighted means over the
batches, so they do not depend on the batch size: each of the objective's terms is a mean over
its batch.

The evaluation draws its random numbers (VLOG's posterior samples, the Suphx-style gates) from a
fork of torch's generator, so evaluating does not change the gradient steps that follow.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import cast

import torch as th

from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.objectives import OfflineObjective


@dataclass
class LossReport:
    """
    The objective on a split.

    :param split: the split
    :param records: records evaluated
    :param loss: the objective's loss, mean over the records
    :param terms: its logged terms (``q_loss``, ``cql_term``, ``bc_loss``, ``kl``, ...), means over the records
    """

    split: str
    records: int
    loss: float
    terms: dict[str, float] = field(default_factory=dict)


def forked_rng(device: th.device) -> AbstractContextManager[None]:
    """A fork of torch's generators (CPU, and the model's GPU): what runs inside leaves them as they were."""
    devices = [device] if device.type == "cuda" else []
    return th.random.fork_rng(devices=devices, device_type="cuda")


def validation_loss(
    model: GuidedDQNBase,
    objective: OfflineObjective,
    dataset: MahjongDataset,
    split: str = "validation",
    batch_size: int = 4096,
    max_records: int | None = None,
) -> LossReport:
    """
    The training objective on the records of ``split``.

    :param model: the model
    :param objective: the objective it trains with
    :param dataset: the dataset
    :param split: ``"validation"`` (held out by game) or ``"train"``
    :param batch_size: records per forward pass
    :param max_records: only the first records of the split (``None``: all)
    :raises ValueError: for an empty split or a batch size below 1
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}.")
    total = dataset.n_records(split) if max_records is None else min(max_records, dataset.n_records(split))
    if total < 1:
        raise ValueError(f"the {split!r} split of {dataset.path} has no records to evaluate the loss on.")
    rows = dataset.split_indices[split]
    sums: dict[str, th.Tensor] = {}
    was_training = model.policy.training
    model.policy.set_training_mode(False)
    try:
        with forked_rng(model.device), th.no_grad():
            for start in range(0, total, batch_size):
                batch = dataset.get(rows[start : min(start + batch_size, total)], augment=False, device=model.device)
                with model.autocast():
                    out = objective(model, cast(OracleReplayBufferSamples, batch))
                n = batch.actions.shape[0]
                for name, value in {"loss": out.loss, **out.logs}.items():
                    sums[name] = sums.get(name, 0.0) + value.detach().float() * n  # type: ignore[assignment]
    finally:
        model.policy.set_training_mode(was_training)
    means = {name: float(value.cpu()) / total for name, value in sums.items()}
    loss = means.pop("loss")
    return LossReport(split, total, loss, means)
