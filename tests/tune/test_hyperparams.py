"""Samplers: every method's sampled arguments build its model, and stay in their ranges."""

from __future__ import annotations

import inspect

import optuna
import pytest

from sb3_vlog.envs.toy import OracleHintBandit
from sb3_vlog.experiments.algos import METHODS, MethodSpec, get_method, register_method
from sb3_vlog.tune.hyperparams import SAMPLERS, get_sampler, sample_dqn_params, sample_vlog_params
from sb3_vlog.vlog import VLOGDQN


def sampled(sampler, n: int = 20) -> list[dict]:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    return [sampler(study.ask()) for _ in range(n)]


def test_vlog_params_are_in_range_and_build_a_model() -> None:
    draws = sampled(sample_vlog_params)
    for params in draws:
        assert 1e-5 <= params["learning_rate"] <= 3e-3
        assert 1.0 <= params["target_kl"] <= 1_000.0 and 1e-6 <= params["beta_init"] <= 1e-2
        assert params["exploration_initial_eps"] == params["exploration_final_eps"]  # the paper's constant epsilon
        assert params["policy_kwargs"]["hidden_size"] in (64, 128, 256, 512)
    assert len({p["learning_rate"] for p in draws}) == len(draws)  # really sampled
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(), **draws[0])
    assert model.target_kl == pytest.approx(draws[0]["target_kl"]) and model.beta == pytest.approx(
        draws[0]["beta_init"], rel=1e-5
    )
    assert model.batch_size == draws[0]["batch_size"]


@pytest.mark.parametrize("method", sorted(SAMPLERS))
def test_every_method_sampler_names_arguments_of_its_algorithm(method: str) -> None:
    spec = get_method(method)
    params = sampled(SAMPLERS[method], n=1)[0]
    accepted: set[str] = set()
    for cls in spec.algo_class.__mro__:
        if "__init__" in vars(cls):
            accepted |= set(inspect.signature(cls.__init__).parameters)
    assert set(params) <= accepted, set(params) - accepted
    if not spec.needs_teacher:  # OPD needs a trained teacher to build
        spec.algo_class("MultiInputPolicy", OracleHintBandit(), **params)


def test_a_method_without_sampler_gets_the_generic_one_with_a_note() -> None:
    register_method("test-vlog-variant", MethodSpec(VLOGDQN, vlog=True))
    try:
        sampler, note = get_sampler("test-vlog-variant")
        assert sampler is sample_vlog_params and "no sampler registered" in note
        register_method("test-dqn-variant", MethodSpec(METHODS["baseline"].algo_class))
        assert get_sampler("test-dqn-variant")[0] is sample_dqn_params
        assert get_sampler("vlog") == (sample_vlog_params, None)
    finally:
        METHODS.pop("test-vlog-variant", None)
        METHODS.pop("test-dqn-variant", None)
    with pytest.raises(ValueError, match="unknown method"):
        get_sampler("no-such-method")
