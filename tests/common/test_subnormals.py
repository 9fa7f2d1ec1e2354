"""flush_denormal: learn() flushes subnormal floats to zero and restores the mode; Adam's stuck moments go to zero."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_vlog import VLOGDQN, AsymmetricPPO, BaselineDQN
from sb3_vlog.common.subnormals import flush_subnormals, subnormals_flushed
from sb3_vlog.envs.toy import OracleHintBandit

SUBNORMAL = 1e-39
TINY = th.finfo(th.float32).tiny

pytestmark = pytest.mark.skipif(
    not th.set_flush_denormal(False), reason="this CPU cannot flush subnormals (torch.set_flush_denormal is False)"
)


class RecordMode(BaseCallback):
    """Records whether subnormals are flushed at each env step of learn()."""

    def __init__(self) -> None:
        super().__init__()
        self.modes: list[bool] = []

    def _on_step(self) -> bool:
        self.modes.append(subnormals_flushed())
        return True


def make(cls: type, **kwargs):
    env = OracleHintBandit(n_contexts=4, n_actions=2)
    if cls is AsymmetricPPO:
        return cls("MultiInputPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu", **kwargs)
    return cls("MultiInputPolicy", env, learning_starts=16, buffer_size=200, batch_size=8, seed=0, device="cpu", **kwargs)


def test_the_context_flushes_inside_and_restores_the_mode_after() -> None:
    assert not subnormals_flushed()
    assert (th.tensor([SUBNORMAL]) * 1.0).item() != 0.0
    with flush_subnormals():
        assert subnormals_flushed()
        assert (th.tensor([SUBNORMAL]) * 1.0).item() == 0.0
        with flush_subnormals():  # nested: the inner exit keeps the outer mode
            pass
        assert subnormals_flushed()
    assert not subnormals_flushed()
    with flush_subnormals(enabled=False):
        assert not subnormals_flushed()
    with pytest.raises(RuntimeError), flush_subnormals():
        raise RuntimeError("boom")
    assert not subnormals_flushed()


def test_adam_keeps_the_moments_of_a_zero_gradient_subnormal_unless_flushed() -> None:
    """The mechanism the option exists for: 0.999 * v rounds back to v a few hundred units above 0."""
    weight = th.zeros(4, requires_grad=True)
    optimizer = th.optim.Adam([weight], lr=1e-3)
    weight.grad = th.full((4,), 1e-15)  # v = 1e-33: subnormal after 11k zero-gradient steps, stuck after 21k
    optimizer.step()
    weight.grad = th.zeros(4)
    for _ in range(30_000):  # longer than 0.999**t takes to bring v down to a few hundred units of 1.4e-45
        optimizer.step()
    state = optimizer.state[weight]
    for name in ("exp_avg", "exp_avg_sq"):
        assert ((state[name] > 0) & (state[name] < TINY)).all(), name  # stuck, subnormal
    with flush_subnormals():
        optimizer.step()
    assert (state["exp_avg"] == 0).all() and (state["exp_avg_sq"] == 0).all()


@pytest.mark.parametrize("cls", [VLOGDQN, BaselineDQN, AsymmetricPPO])
def test_learn_runs_flushed_by_default_and_restores_the_mode(cls: type) -> None:
    record = RecordMode()
    make(cls).learn(64, callback=record)
    assert record.modes and all(record.modes)
    assert not subnormals_flushed()


@pytest.mark.parametrize("cls", [VLOGDQN, AsymmetricPPO])
def test_flush_denormal_false_leaves_the_mode_and_is_saved(cls: type, tmp_path: Path) -> None:
    model = make(cls, flush_denormal=False)
    record = RecordMode()
    model.learn(64, callback=record)
    assert record.modes and not any(record.modes)
    model.save(tmp_path / "m.zip")
    loaded = cls.load(tmp_path / "m.zip", device="cpu")
    assert loaded.flush_denormal is False
    assert cls.load(tmp_path / "m.zip", device="cpu", custom_objects={"flush_denormal": True}).flush_denormal is True


def test_the_mode_is_restored_when_learn_raises() -> None:
    class Boom(BaseCallback):
        def _on_step(self) -> bool:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        make(VLOGDQN).learn(64, callback=Boom())
    assert not subnormals_flushed()


@pytest.mark.parametrize("cls", [VLOGDQN, AsymmetricPPO])
@pytest.mark.parametrize("bad", [1, "yes", None])
def test_a_non_bool_flush_denormal_is_refused(cls: type, bad: object) -> None:
    with pytest.raises(TypeError, match="flush_denormal must be True or False"):
        make(cls, flush_denormal=bad)
