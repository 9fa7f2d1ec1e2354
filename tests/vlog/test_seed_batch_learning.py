"""A batch of 4 seeds on the oracle-hint bandit learns as 4 separate runs do (within their SEM), in fp32 and in bf16."""

import numpy as np
import pytest

from sb3_vlog.common.precision import bf16_support
from sb3_vlog.common.seed_batch import SeedBatch, SeedStreams

from .test_learning import BUDGET, THRESHOLD, make_model, success_rate

SEEDS = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def separate() -> np.ndarray:
    """The success of 4 separate fp32 runs."""
    return np.array([success_rate(make_model(seed).learn(BUDGET)) for seed in SEEDS])


def _batched(precision: str) -> np.ndarray:
    streams = SeedStreams(len(SEEDS))
    models = []
    for k, seed in enumerate(SEEDS):
        models.append(make_model(seed, precision=precision))
        streams.capture(k)
    SeedBatch(models, streams, allow_bf16=precision == "bf16").learn(BUDGET)
    return np.array([success_rate(model) for model in models])


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_a_seed_batch_learns_the_hint_bandit_as_separate_runs(separate: np.ndarray, precision: str) -> None:
    if precision == "bf16" and not bf16_support("cpu")[0]:
        pytest.skip(f"this CPU has no bf16 units ({bf16_support('cpu')[1]}): the bf16 batch would run fp32")
    batched = _batched(precision)
    sem = separate.std(ddof=1) / np.sqrt(len(SEEDS))
    print("separate fp32", separate, f"batched {precision}", batched, "sem", sem)
    assert separate.mean() >= THRESHOLD and batched.mean() >= THRESHOLD, (separate, batched)
    assert abs(batched.mean() - separate.mean()) <= max(sem, 1 / 400), (separate, batched)  # 1/400: one test context
