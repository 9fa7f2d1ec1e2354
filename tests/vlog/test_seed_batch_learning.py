"""A batch of 4 seeds on the oracle-hint bandit learns as 4 separate runs do (within their SEM)."""

import numpy as np
import pytest

from sb3_vlog.common.seed_batch import SeedBatch, SeedStreams

from .test_learning import BUDGET, THRESHOLD, make_model, success_rate

SEEDS = [0, 1, 2, 3]


@pytest.mark.slow
def test_a_seed_batch_learns_the_hint_bandit_as_separate_runs() -> None:
    separate = np.array([success_rate(make_model(seed).learn(BUDGET)) for seed in SEEDS])
    streams = SeedStreams(len(SEEDS))
    models = []
    for k, seed in enumerate(SEEDS):
        models.append(make_model(seed))
        streams.capture(k)
    SeedBatch(models, streams).learn(BUDGET)
    batched = np.array([success_rate(model) for model in models])
    sem = separate.std(ddof=1) / np.sqrt(len(SEEDS))
    print("separate", separate, "batched", batched, "sem", sem)
    assert separate.mean() >= THRESHOLD and batched.mean() >= THRESHOLD, (separate, batched)
    assert abs(batched.mean() - separate.mean()) <= max(sem, 1 / 400), (separate, batched)  # 1/400: one test context
