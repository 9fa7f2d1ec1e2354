"""The seed batch: one batched gradient step equals K single-model steps (MLP and CNN encoders); the batch tracks K
runs; saves load."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_vlog import VLOGDQN, BaselineDQN, MahjongCNN, MinAtarCNN, OracleDQN
from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.latent import latent_noise, recorded_noise, replayed_noise
from sb3_vlog.common.seed_batch import SeedBatch, SeedStreams
from sb3_vlog.envs.toy import OracleHintBandit

ATOL, RTOL = 1e-6, 1e-5
"""fp32: the batched products sum in another order than the single model's, nothing else differs."""

METHODS = {
    "vlog": (VLOGDQN, {}),
    "vlog-beta": (VLOGDQN, {"prior_kl_scale": "beta"}),
    "vlog-no-oracle": (VLOGDQN, {"policy_kwargs": {"posterior_input": "executor"}}),
    "vlog-fixed-beta": (VLOGDQN, {"target_kl": None}),
    "baseline": (BaselineDQN, {}),
}


class TileFrames(gym.Env):
    """Random Mahjong-shaped frames, (channels, 34) binary planes, executor and oracle: data for MahjongCNN."""

    observation_space: spaces.Dict

    def __init__(self, executor: int = 6, oracle: int = 3, n_actions: int = 5) -> None:
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(0, 1, (executor, 34), np.bool_), "oracle": spaces.Box(0, 1, (oracle, 34), np.bool_)}
        )
        self.action_space = spaces.Discrete(n_actions)
        self._steps = 0

    def _obs(self) -> dict[str, np.ndarray]:
        return {key: self.np_random.random(space.shape) < 0.3 for key, space in self.observation_space.spaces.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._steps = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        self._steps += 1
        return self._obs(), float(action == 0) - 0.2, self._steps >= 8, False, {}


def minatar_breakout() -> gym.Env:
    pytest.importorskip("minatar")
    from sb3_vlog.envs.minatar import NoisyMinAtarEnv

    return NoisyMinAtarEnv("Breakout")  # the noisy executor frame (uint8) and the clean oracle (bool)


ENCODERS: dict[str, tuple[Callable[[], gym.Env], dict[str, Any]]] = {
    "mlp": (OracleHintBandit, {}),
    "minatar-cnn": (minatar_breakout, {"features_extractor_class": MinAtarCNN}),
    "mahjong-cnn": (TileFrames, {"features_extractor_class": MahjongCNN}),
}
"""Each encoder's env and policy kwargs (hidden size 16 for all)."""


def make(method: str, seed: int, encoder: str = "mlp", **overrides: Any) -> GuidedDQNBase:
    cls, extra = METHODS[method]
    make_env, encoder_kwargs = ENCODERS[encoder]
    kwargs: dict[str, Any] = dict(learning_starts=50, train_freq=1, learning_rate=1e-3, batch_size=16, seed=seed)
    if encoder != "mlp":
        kwargs["buffer_size"] = 1_000
    kwargs.update({k: v for k, v in extra.items() if k != "policy_kwargs"})
    kwargs.update(overrides)
    policy_kwargs = dict(hidden_size=16, **encoder_kwargs, **extra.get("policy_kwargs", {}))
    return cls("MultiInputPolicy", make_env(), policy_kwargs=policy_kwargs, **kwargs)


def batch_of(method: str, seeds: list[int], encoder: str = "mlp", **overrides: Any) -> tuple[list[GuidedDQNBase], SeedStreams]:
    streams = SeedStreams(len(seeds))
    models = []
    for k, seed in enumerate(seeds):
        models.append(make(method, seed, encoder, **overrides))
        streams.capture(k)  # each seed's stream starts where its own run's would
    return models, streams


def assert_state_close(single: Any, batched: Any, what: str) -> None:
    if isinstance(single, th.Tensor):
        th.testing.assert_close(batched, single, atol=ATOL, rtol=RTOL, msg=lambda m: f"{what}: {m}")
    elif isinstance(single, dict):
        assert single.keys() == batched.keys(), what
        for key in single:
            assert_state_close(single[key], batched[key], f"{what}.{key}")
    elif isinstance(single, list | tuple):
        assert len(single) == len(batched), what
        for i, (a, b) in enumerate(zip(single, batched, strict=True)):
            assert_state_close(a, b, f"{what}[{i}]")
    else:
        assert single == batched, what


def check_one_batched_step(method: str, n_seeds: int, encoder: str) -> None:
    """One batched gradient step, given the same minibatches and latent noise, equals K single-model ``train()`` steps."""
    seeds = list(range(n_seeds))
    # two identical sets of K models, trained 70 steps each (20 gradient steps) so that Adam and beta have a history
    singles = [make(method, s, encoder).learn(70) for s in seeds]
    copies = [make(method, s, encoder).learn(70) for s in seeds]
    for a, b in zip(singles, copies, strict=True):
        assert all(th.equal(p, q) for p, q in zip(a.policy.parameters(), b.policy.parameters(), strict=True))
    batch = SeedBatch(copies)
    batches, noise = [], []
    for model in singles:
        data = model.replay_buffer.sample(16)  # type: ignore[union-attr]
        shapes: list[tuple[int, ...]] = []
        with th.no_grad(), latent_noise(recorded_noise(shapes)):
            model.step_losses(data)  # type: ignore[arg-type]
        batches.append(data)
        noise.append([th.randn(shape) for shape in shapes])
    assert (len(noise[0]) == 3) == (METHODS[method][0] is VLOGDQN)  # z' online, z' target, z
    for model, data, eps in zip(singles, batches, noise, strict=True):
        model.replay_buffer.sample = lambda *args, data=data, **kwargs: data  # type: ignore[method-assign,union-attr,misc]
        with latent_noise(replayed_noise(eps)):
            model.train(gradient_steps=1, batch_size=16)
    batch.step(batches, noise)  # type: ignore[arg-type]
    for k, (single, batched) in enumerate(zip(singles, copies, strict=True)):
        assert_state_close(single.policy.state_dict(), batched.policy.state_dict(), f"seed {k} parameters")
        assert_state_close(single.policy.optimizer.state_dict(), batched.policy.optimizer.state_dict(), f"seed {k} Adam state")
        if isinstance(single, VLOGDQN):
            assert isinstance(batched, VLOGDQN)
            assert_state_close(single.beta_coef.state_dict(), batched.beta_coef.state_dict(), f"seed {k} beta")
            assert single.beta == pytest.approx(batched.beta, rel=RTOL)
            if single.beta_coef.optimizer is not None:
                assert batched.beta_coef.optimizer is not None
                assert_state_close(
                    single.beta_coef.optimizer.state_dict(), batched.beta_coef.optimizer.state_dict(), f"seed {k} beta Adam"
                )
    if METHODS[method][0] is VLOGDQN and "target_kl" not in METHODS[method][1]:
        assert singles[0].beta != pytest.approx(1e-5, rel=1e-3)  # beta did move: its step was compared


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("n_seeds", [1, 3])
def test_one_batched_step_equals_k_single_train_steps(method: str, n_seeds: int) -> None:
    check_one_batched_step(method, n_seeds, "mlp")


@pytest.mark.parametrize("encoder", ["minatar-cnn", "mahjong-cnn"])
@pytest.mark.parametrize("method", ["vlog", "vlog-no-oracle", "baseline"])
def test_one_batched_cnn_step_equals_k_single_train_steps(method: str, encoder: str) -> None:
    """The CNN encoders under vmap (each convolution one grouped convolution over the seeds), on noisy MinAtar
    frames (uint8 executor, bool oracle, the compact buffer) and on Mahjong-shaped planes."""
    check_one_batched_step(method, 3, encoder)


@pytest.mark.parametrize(("method", "encoder", "steps"), [("baseline", "mlp", 350), ("vlog", "minatar-cnn", 110)])
def test_the_batch_tracks_separate_runs(method: str, encoder: str, steps: int) -> None:
    """Streams, epsilon-greedy, learning starts, target updates and sampling as each seed's own run: the
    Baseline's 300 gradient steps on the bandit (VLOG's 60 on MinAtar, acting through the batched CNN)
    land within float rounding of two separate runs'. (On MinAtar, past about 60 gradient steps seed 3's
    rounding differences grow tenfold every ~12 steps, as between two separate runs with and without oneDNN's
    convolutions, which differ by 6e-2 after 100 steps: the test stops before.)"""
    overrides = dict(target_update_interval=100)
    singles = [make(method, s, encoder, **overrides).learn(steps) for s in (3, 4)]
    models, streams = batch_of(method, [3, 4], encoder, **overrides)
    SeedBatch(models, streams).learn(steps)
    for single, batched in zip(singles, models, strict=True):
        assert np.array_equal(single.replay_buffer.actions, batched.replay_buffer.actions)  # type: ignore[union-attr]
        assert single._n_updates == batched._n_updates == steps - 50
        for p, q in zip(single.policy.parameters(), batched.policy.parameters(), strict=True):
            th.testing.assert_close(q, p, atol=1e-5, rtol=1e-4)
        assert single.last_train_stats["loss"] == pytest.approx(batched.last_train_stats["loss"], rel=1e-4)


@pytest.mark.parametrize("method", ["vlog", "baseline"])
def test_each_seed_saves_alone_and_loads_into_its_class(method: str, tmp_path: Path) -> None:
    models, streams = batch_of(method, [0, 1, 2])
    SeedBatch(models, streams).learn(120)
    alone = make(method, 0).learn(120)
    alone.save(tmp_path / "alone.zip")
    cls = METHODS[method][0]
    obs, _ = OracleHintBandit().reset(seed=5)
    for k, model in enumerate(models):
        path = tmp_path / f"seed_{k}.zip"
        model.save(path)
        assert path.stat().st_size < 1.3 * (tmp_path / "alone.zip").stat().st_size  # its own slice, not K seeds'
        loaded = cls.load(path)
        for p, q in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
            assert th.equal(p, q)
        assert_state_close(model.policy.optimizer.state_dict(), loaded.policy.optimizer.state_dict(), "Adam")
        assert loaded.policy.optimizer.state_dict()["state"], "the optimizer state was saved"
        action, _ = loaded.predict({"observation": obs["observation"]}, deterministic=True)
        expected, _ = model.predict({"observation": obs["observation"]}, deterministic=True)
        assert int(action) == int(expected)
        if isinstance(model, VLOGDQN):
            assert loaded.beta == model.beta != pytest.approx(1e-5, rel=1e-3)
    assert models[0].beta != models[1].beta if isinstance(models[0], VLOGDQN) else True


def test_seed_batch_refuses_what_it_cannot_run() -> None:
    oracle = OracleDQN("MultiInputPolicy", OracleHintBandit(), policy_kwargs=dict(hidden_size=16), learning_starts=10)
    with pytest.raises(ValueError, match=r"runs VLOGDQN .* and BaselineDQN .* only: OracleDQN"):
        SeedBatch([oracle])
    with pytest.raises(ValueError, match="does not clip gradients"):
        SeedBatch([make("vlog", 0, max_grad_norm=10.0)])
    with pytest.raises(ValueError, match="train_freq in env steps"):
        SeedBatch([make("vlog", 0, train_freq=(1, "episode"))])
    with pytest.raises(ValueError, match="models' batch_size differ"):
        SeedBatch([make("vlog", 0), make("vlog", 1, batch_size=32)])
    with pytest.raises(ValueError, match="every model must be a VLOGDQN"):
        SeedBatch([make("vlog", 0), make("baseline", 1)])
    bf16 = make("vlog", 0, precision="bf16")
    if bf16.run_precision == "bf16":  # a CPU without bf16 units runs fp32 (and says so): nothing to refuse
        with pytest.raises(ValueError, match="runs fp32 only"):
            SeedBatch([bf16])


class OwnCNN(MahjongCNN):
    """An encoder of one's own (here a subclass that changes nothing): its convolutions have not been shown to batch."""


def test_seed_batch_refuses_convolutions_outside_the_papers_encoders() -> None:
    model = BaselineDQN(
        "MultiInputPolicy", TileFrames(), buffer_size=100, policy_kwargs=dict(hidden_size=16, features_extractor_class=OwnCNN)
    )
    with pytest.raises(
        ValueError, match=r"only inside MinAtarCNN and MahjongCNN .*: this policy's q_net\.encoder\.cnn\.0 is a Conv1d"
    ):
        SeedBatch([model])
