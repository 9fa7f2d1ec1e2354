"""Every value method shows its real constructor arguments (no ``**kwargs``) and passes them on."""

import inspect
import re

import pytest

from sb3_vlog import OPDDQN, VLOGDQN, VLOGQRDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.envs.toy import OracleHintBandit

METHODS = [VLOGDQN, SuphxDQN, OPDDQN, BaselineDQN, OracleDQN, VLOGQRDQN]
BASE_PARAMS = {
    name: p
    for name, p in inspect.signature(GuidedDQNBase.__init__).parameters.items()
    if name not in ("self", "policy", "env")
}


@pytest.mark.parametrize("cls", METHODS, ids=lambda c: c.__name__)
def test_signature_lists_every_hyperparameter_with_the_base_default(cls: type) -> None:
    params = inspect.signature(cls.__init__).parameters
    assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()), f"{cls.__name__} takes **kwargs"
    for name, base in BASE_PARAMS.items():
        assert name in params, f"{cls.__name__} lacks {name}"
        assert params[name].default == base.default, f"{cls.__name__}.{name}"


@pytest.mark.parametrize("cls", METHODS, ids=lambda c: c.__name__)
def test_every_argument_is_documented(cls: type) -> None:
    doc = inspect.getdoc(cls) or ""
    if "__init__" not in vars(cls):  # inherits the constructor: documented where it is defined
        doc += "\n" + "\n".join(inspect.getdoc(c) or "" for c in cls.__mro__ if "__init__" in vars(c))
    for name in inspect.signature(cls.__init__).parameters:
        if name != "self":
            assert f":param {name}:" in doc, f"{cls.__name__} does not document {name}"


@pytest.mark.parametrize("cls", [VLOGDQN, SuphxDQN, OPDDQN], ids=lambda c: c.__name__)
def test_arguments_reach_the_model(cls: type) -> None:
    model = cls(
        "MultiInputPolicy",
        OracleHintBandit(),
        learning_rate=3e-4,
        buffer_size=123,
        learning_starts=7,
        batch_size=9,
        gamma=0.9,
        train_freq=2,
        target_update_interval=11,
        exploration_final_eps=0.05,
        max_grad_norm=1.5,
        seed=3,
        device="cpu",
    )
    assert (model.learning_rate, model.buffer_size, model.learning_starts, model.batch_size) == (3e-4, 123, 7, 9)
    assert (model.gamma, model.train_freq.frequency, model.target_update_interval) == (0.9, 2, 11)
    assert (model.exploration_final_eps, model.max_grad_norm, model.seed) == (0.05, 1.5, 3)
    assert model.replay_buffer.buffer_size == 123


@pytest.mark.parametrize("cls", METHODS, ids=lambda c: c.__name__)
def test_no_documented_argument_is_missing_from_the_signature(cls: type) -> None:
    params = set(inspect.signature(cls.__init__).parameters)
    documented = set(re.findall(r":param (\w+):", inspect.getdoc(cls) or ""))
    assert documented <= params, f"{cls.__name__} documents {sorted(documented - params)}, which it does not take"
