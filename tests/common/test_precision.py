"""precision: bf16 gives the fp32 update within bf16 rounding; it is saved; unknown values are refused; the fallback warns."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_vlog import VLOGDQN, VLOGQRDQN, BaselineDQN
from sb3_vlog.common import precision as precision_module
from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.precision import bf16_support, check_precision, resolve_precision
from sb3_vlog.envs.toy import OracleHintBandit

BF16_CPU = bf16_support("cpu")[0]
needs_bf16 = pytest.mark.skipif(not BF16_CPU, reason="this CPU has no bf16 units: bf16 falls back to fp32 here")

LOSS_RTOL = 1e-2
"""Losses of one step, bf16 vs fp32, relative (measured: 0.01-0.05 %). bf16 keeps 8 bits of mantissa
(0.4 % per rounding); the inputs, weights and activations of each matrix product are rounded."""

GRAD_RTOL = 3e-2
"""The gradient of one step, bf16 vs fp32: ``||g_bf16 - g_fp32|| / ||g_fp32||`` over all the network's
parameters (measured: 0.3-0.9 %)."""

COSINE_MIN = 0.95
"""The least cosine similarity of each parameter's gradient, bf16 vs fp32 (measured: at least 0.986;
the smallest, VLOG's posterior hidden layer, is a sum of nearly cancelling paths, 17 % apart in norm)."""


def make(cls: type[GuidedDQNBase] = VLOGDQN, precision: str = "fp32", **kwargs) -> GuidedDQNBase:
    policy_kwargs = dict(hidden_size=64)
    if cls is VLOGQRDQN:
        policy_kwargs["n_quantiles"] = 8
    return cls(
        "MultiInputPolicy",
        OracleHintBandit(n_contexts=8, n_actions=4),
        learning_starts=64,
        batch_size=32,
        policy_kwargs=policy_kwargs,
        precision=precision,
        seed=0,
        device="cpu",
        **kwargs,
    )


def one_step(model: GuidedDQNBase, batch, seed: int = 1) -> tuple[dict[str, float], dict[str, th.Tensor]]:
    model.replay_buffer.sample = lambda *args, **kwargs: batch  # type: ignore[method-assign,union-attr]
    th.manual_seed(seed)  # the same posterior samples
    model.train(gradient_steps=1, batch_size=32)
    grads = {name: p.grad.clone() for name, p in model.policy.q_net.named_parameters() if p.grad is not None}
    return dict(model.last_train_stats), grads


@needs_bf16
@pytest.mark.parametrize("cls", [VLOGDQN, BaselineDQN, VLOGQRDQN])
def test_bf16_step_is_the_fp32_step_within_bf16_rounding(cls: type[GuidedDQNBase]) -> None:
    fp32, bf16 = make(cls, "fp32"), make(cls, "bf16")
    assert (fp32.run_precision, bf16.run_precision) == ("fp32", "bf16")
    bf16.policy.load_state_dict(fp32.policy.state_dict())
    fp32.learn(64)  # random actions only (learning_starts): fills the buffer
    bf16.set_logger(configure(None, []))
    batch = fp32.replay_buffer.sample(32)  # type: ignore[union-attr]
    stats32, grads32 = one_step(fp32, batch)
    stats16, grads16 = one_step(bf16, batch)
    assert stats16.keys() == stats32.keys()
    for name in ("loss", "q_loss", *(["kl"] if "kl" in stats32 else [])):
        assert stats16[name] == pytest.approx(stats32[name], rel=LOSS_RTOL), name
    assert grads16.keys() == grads32.keys() and len(grads32) > 4
    g32 = th.cat([g.flatten() for g in grads32.values()])
    g16 = th.cat([g.flatten() for g in grads16.values()])
    assert g16.dtype == th.float32  # the master weights' gradients stay fp32
    assert ((g16 - g32).norm() / g32.norm()).item() < GRAD_RTOL
    for name, g in grads32.items():
        if g.norm() > 0:
            cosine = th.nn.functional.cosine_similarity(grads16[name].flatten(), g.flatten(), dim=0).item()
            assert cosine > COSINE_MIN, f"{name}: cosine {cosine:.4f}"
    for p in bf16.policy.parameters():
        assert p.dtype == th.float32


@needs_bf16
def test_bf16_runs_the_networks_in_bf16_and_the_terms_in_fp32() -> None:
    model = make(VLOGDQN, "bf16")
    model.learn(64)
    data = model.replay_buffer.sample(32)  # type: ignore[union-attr]
    seen: list[th.dtype] = []
    hook = model.q_net.decoder.body[0].register_forward_hook(lambda module, args, out: seen.append(out.dtype))
    with model.autocast():
        terms = model.value_terms(data)
        loss = model.value_loss(terms, data) + terms.regularizer
    hook.remove()
    assert seen and all(dtype == th.bfloat16 for dtype in seen)  # the matrix products in bf16
    assert terms.target is not None
    for tensor in (terms.q_values, terms.target, terms.logs["kl"], loss):
        assert tensor.dtype == th.float32  # Q, the TD target, the KL and the loss in fp32
    fp32 = make(VLOGDQN, "fp32")
    with fp32.autocast():
        out = fp32.q_net.decoder.body[0](th.zeros(2, fp32.q_net.decoder.body[0].in_features))
    assert out.dtype == th.float32  # fp32: no autocast at all


def test_predict_runs_in_fp32_whatever_the_precision() -> None:
    model = make(VLOGDQN, "bf16")
    obs = model.observation_space.sample()
    q = model.q_net.acting_q_values(model.policy.obs_to_tensor(obs)[0])
    assert q.dtype == th.float32


def test_precision_is_saved_and_loaded(tmp_path: Path) -> None:
    for cls, precision in ((VLOGDQN, "bf16"), (BaselineDQN, "bf16"), (VLOGDQN, "fp32")):
        model = make(cls, precision)
        model.save(tmp_path / "model.zip")
        loaded = cls.load(tmp_path / "model.zip", device="cpu")
        assert loaded.precision == precision
        assert loaded.run_precision == (precision if BF16_CPU else "fp32")
    assert make(VLOGDQN).precision == "fp32"  # the default


@pytest.mark.parametrize("bad", ["fp16", "BF16", "float32", None, 16])
def test_an_unknown_precision_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match=r"VLOGDQN: precision must be one of 'fp32', 'bf16', got"):
        make(VLOGDQN, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="precision must be one of"):
        check_precision(bad, "X")


def test_a_cpu_without_bf16_units_falls_back_to_fp32_and_warns_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(precision_module, "_cpu_flags", lambda: {"avx2", "avx512f"})
    monkeypatch.setattr(precision_module, "_warned", set())
    assert bf16_support("cpu") == (False, "this CPU has none of the bf16 units amx_bf16 or avx512_bf16")
    with pytest.warns(RuntimeWarning, match=r"precision='bf16' falls back to fp32 on cpu: this CPU has none"):
        model = make(VLOGDQN, "bf16")
    assert model.precision == "bf16" and model.run_precision == "fp32"  # asked for bf16, runs fp32
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once: a second model does not warn again
        second = make(VLOGDQN, "bf16")
        assert second.run_precision == "fp32"
        second.learn(70)  # and trains in fp32
    monkeypatch.setattr(precision_module, "_cpu_flags", lambda: {"avx512_bf16"})
    assert resolve_precision("bf16", "cpu", "X") == ("bf16" if th.backends.mkldnn.is_available() else "fp32")


def test_other_devices_fall_back(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(precision_module, "_warned", set())
    with pytest.warns(RuntimeWarning, match="offered on cpu and cuda only"):
        assert resolve_precision("bf16", "meta", "X") == "fp32"
    assert resolve_precision("fp32", "meta", "X") == "fp32"
    if not th.cuda.is_available():
        assert bf16_support("cuda")[0] is False


def test_the_cuda_check_counts_native_bf16_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CUDA branch as far as a CPU-only machine can check it: native bf16 only, never emulation."""
    asked: list[bool] = []

    def is_bf16_supported(including_emulation: bool = True) -> bool:
        asked.append(including_emulation)
        return native

    monkeypatch.setattr(th.cuda, "is_available", lambda: True)
    monkeypatch.setattr(th.cuda, "is_bf16_supported", is_bf16_supported)
    native = True
    assert bf16_support("cuda:0") == (True, "")
    native = False
    supported, reason = bf16_support("cuda")
    assert not supported and "no native bf16" in reason
    assert asked == [False, False]
    with precision_module.autocast_context("fp32", "cuda"):  # fp32: no autocast, on any device
        pass
