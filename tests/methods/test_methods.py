"""The comparison methods: each test fails if the method's defining rule breaks."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_vlog import OPDDQN, VLOGDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit
from sb3_vlog.suphx import oracle_keep_probability

TOY = dict(n_contexts=8, n_actions=4)
SMALL = dict(learning_starts=20, train_freq=1, policy_kwargs=dict(hidden_size=16), seed=0)


def toy() -> OracleHintBandit:
    return OracleHintBandit(**TOY)


def batch(model, n: int = 32, with_oracle: bool = True) -> OracleReplayBufferSamples:
    gen = th.Generator().manual_seed(0)
    obs = {"observation": th.randn(n, 8, generator=gen), "oracle": th.randn(n, 4, generator=gen)}
    nxt = {"observation": th.randn(n, 8, generator=gen), "oracle": th.randn(n, 4, generator=gen)}
    if not with_oracle:
        obs, nxt = {"observation": obs["observation"]}, {"observation": nxt["observation"]}
    return OracleReplayBufferSamples(
        observations=obs,
        actions=th.randint(0, 4, (n, 1), generator=gen),
        next_observations=nxt,
        dones=th.zeros(n, 1),
        rewards=th.randn(n, 1, generator=gen),
    )


# ----------------------------------------------------------------------------- Baseline / no-oracle
@pytest.mark.parametrize(
    "make",
    [
        lambda: BaselineDQN("MultiInputPolicy", toy(), **SMALL),
        lambda: VLOGDQN(
            "MultiInputPolicy", toy(), **{**SMALL, "policy_kwargs": dict(hidden_size=16, posterior_input="executor")}
        ),
    ],
    ids=["baseline", "vlog-no-oracle"],
)
def test_never_reads_the_oracle_keys(make) -> None:
    model = make()
    data = batch(model, with_oracle=False)  # a KeyError here would mean an oracle key is read
    terms = model.value_terms(data)
    assert terms.q_values.shape == (32, 4) and terms.target is not None
    full = batch(model, with_oracle=True)
    th.manual_seed(0)
    a = model.value_terms(full).q_values
    th.manual_seed(0)
    b = model.value_terms(
        full._replace(observations={**full.observations, "oracle": full.observations["oracle"] * 100})
    ).q_values
    th.testing.assert_close(a, b)


def test_baseline_architecture() -> None:
    model = BaselineDQN("MultiInputPolicy", toy())
    net = model.q_net
    assert net.input_keys == ("observation",)
    assert net.latent.net[0].out_features == 256  # deterministic latent Linear(hidden)+ReLU
    assert [m.out_features for m in net.decoder.body if isinstance(m, th.nn.Linear)] == [256, 256]


# ----------------------------------------------------------------------------------------- Oracle
def test_oracle_acts_on_the_oracle_and_says_so_when_missing() -> None:
    model = OracleDQN("MultiInputPolicy", toy(), **SMALL)
    assert model.q_net.input_keys == ("observation", "oracle")
    obs = {"observation": np.zeros(8, np.float32), "oracle": np.eye(4, dtype=np.float32)[1]}
    model.predict(obs, deterministic=True)
    with pytest.raises(ValueError, match=r"acts on the oracle observation.*needs the keys \['observation', 'oracle'\]"):
        model.predict({"observation": obs["observation"]}, deterministic=True)
    # its Q-values depend on the oracle
    q1 = model.q_net.q_values({"observation": th.zeros(1, 8), "oracle": th.zeros(1, 4)})
    q2 = model.q_net.q_values({"observation": th.zeros(1, 8), "oracle": th.ones(1, 4)})
    assert not th.allclose(q1, q2)


# ------------------------------------------------------------------------------------------ Suphx
def test_keep_probability_formula() -> None:
    assert oracle_keep_probability(0.0) == 1.0
    assert oracle_keep_probability(1 / 3) == pytest.approx(0.5)
    assert oracle_keep_probability(2 / 3) == pytest.approx(0.0, abs=1e-12)
    assert oracle_keep_probability(0.9) == 0.0
    assert oracle_keep_probability(0.25, fade_fraction=0.5) == pytest.approx(0.5)


class _RecordKeep(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.records: list[tuple[float, float]] = []

    def _on_step(self) -> bool:
        # SB3 updates the progress after the callbacks: at step t it still reflects t - 1 steps done
        self.records.append(((self.num_timesteps - 1) / self.locals["total_timesteps"], self.model.keep_probability))
        return True


def test_suphx_keep_probability_follows_the_schedule_during_learn() -> None:
    model = SuphxDQN("MultiInputPolicy", toy(), **SMALL)
    recorder = _RecordKeep()
    model.learn(300, callback=recorder)
    progress, keep = np.array(recorder.records).T
    np.testing.assert_allclose(keep, np.maximum(1 - 1.5 * progress, 0), atol=1e-9)
    assert keep[-1] == 0.0 and keep[0] > 0.99


def test_suphx_gates_rate_and_same_gate_for_both_states(monkeypatch: pytest.MonkeyPatch) -> None:
    model = SuphxDQN("MultiInputPolicy", toy(), **SMALL)
    model._current_progress_remaining = 0.7  # progress 0.3 -> g = 1 - 1.5 * 0.3 = 0.55
    data = batch(model, n=4000)
    gates = model._gates(data)["oracle"]
    assert gates.shape == (4000, 4)
    assert set(gates.unique().tolist()) <= {0.0, 1.0}
    assert abs(gates.mean().item() - 0.55) < 4 * np.sqrt(0.55 * 0.45 / gates.numel())
    seen = []
    original = model.q_net.q_values

    def spy(obs, gates=None):
        seen.append(gates)
        return original(obs, gates)

    monkeypatch.setattr(model.q_net, "q_values", spy)
    model.value_terms(batch(model))
    assert len(seen) == 2 and seen[0] is seen[1]  # next state and current state: the same delta


def test_suphx_actions_ignore_the_oracle_at_the_end() -> None:
    model = SuphxDQN("MultiInputPolicy", toy(), **SMALL)
    rng = np.random.default_rng(0)
    executor = rng.normal(size=(256, 8)).astype(np.float32)

    def rollout_actions(keep: float, oracle: np.ndarray) -> np.ndarray:
        model.policy.oracle_keep_prob = keep
        try:
            return model.policy.predict({"observation": executor, "oracle": oracle}, deterministic=True)[0]
        finally:
            model.policy.oracle_keep_prob = None

    oracle_a = rng.normal(size=(256, 4)).astype(np.float32) * 10
    oracle_b = rng.normal(size=(256, 4)).astype(np.float32) * 10
    # at the start (g = 1) rollout actions use the oracle ...
    assert (rollout_actions(1.0, oracle_a) != rollout_actions(1.0, oracle_b)).any()
    # ... after 2/3 of training (g = 0) they ignore it
    np.testing.assert_array_equal(rollout_actions(0.0, oracle_a), rollout_actions(0.0, oracle_b))
    # predict() (evaluation, deployment) never reads it: zeros in its place
    plain, _ = model.predict({"observation": executor}, deterministic=True)
    np.testing.assert_array_equal(plain, rollout_actions(0.0, oracle_a))
    np.testing.assert_array_equal(plain, model.predict({"observation": executor, "oracle": oracle_a}, deterministic=True)[0])


@pytest.mark.parametrize("rollout_oracle", [False, True])
def test_suphx_rollouts_act_on_zeros_unless_asked_for_the_faded_oracle(rollout_oracle: bool) -> None:
    model = SuphxDQN("MultiInputPolicy", toy(), rollout_oracle=rollout_oracle, **{**SMALL, "learning_starts": 0})
    model.exploration_rate = 0.0  # greedy rollout actions
    model._setup_learn(1_000)  # g = 1 at the start of training: the faded oracle is all there
    rng = np.random.default_rng(1)
    executor = rng.normal(size=(64, 8)).astype(np.float32)
    actions = []
    for oracle in (rng.normal(size=(64, 4)).astype(np.float32) * 10, rng.normal(size=(64, 4)).astype(np.float32) * 10):
        model._last_obs = {"observation": executor, "oracle": oracle}  # type: ignore[assignment]
        actions.append(model._sample_action(learning_starts=0, n_envs=64)[0])
    plain, _ = model.predict({"observation": executor}, deterministic=True)
    if rollout_oracle:
        assert (actions[0] != actions[1]).any()  # the rollout read the oracle
    else:
        np.testing.assert_array_equal(actions[0], actions[1])  # zeros in its place, as predict()
        np.testing.assert_array_equal(actions[0], plain)


# -------------------------------------------------------------------------------------------- OPD
@pytest.fixture(scope="module")
def teacher() -> OracleDQN:
    return OracleDQN("MultiInputPolicy", toy(), **SMALL).learn(100)


def test_opd_with_mu_zero_is_the_baseline_loss(teacher: OracleDQN) -> None:
    student = OPDDQN("MultiInputPolicy", toy(), teacher=teacher, mu=0.0, **SMALL)
    baseline = BaselineDQN("MultiInputPolicy", toy(), **SMALL)
    baseline.q_net.load_state_dict(student.q_net.state_dict())
    baseline.q_net_target.load_state_dict(student.q_net_target.state_dict())
    data = batch(student)
    s, b = student.value_terms(data), baseline.value_terms(data)
    th.testing.assert_close(s.q_values, b.q_values)
    th.testing.assert_close(s.target, b.target)
    assert s.regularizer.item() == 0.0 and b.regularizer.item() == 0.0


def test_opd_distillation_term_and_frozen_teacher(teacher: OracleDQN) -> None:
    student = OPDDQN("MultiInputPolicy", toy(), teacher=teacher, mu=10.0, **SMALL)
    data = batch(student)
    terms = student.value_terms(data)
    q_s = terms.q_values.gather(1, data.actions)
    q_t = teacher.q_net.q_values(data.observations).gather(1, data.actions)
    expected = 10.0 * (0.5 * (q_s - q_t) ** 2).mean()
    th.testing.assert_close(terms.regularizer, expected)
    before = copy.deepcopy(teacher.q_net.state_dict())
    teacher.q_net.zero_grad(set_to_none=True)  # grads left from the teacher's own training
    student.learn(200)
    for key, value in teacher.q_net.state_dict().items():
        th.testing.assert_close(value, before[key])
    assert all(p.grad is None and not p.requires_grad for p in student.teacher_net.parameters())


def test_opd_keeps_the_teacher_without_init_setup_and_leaves_the_callers_model_alone(teacher: OracleDQN) -> None:
    grads_before = [p.requires_grad for p in teacher.q_net.parameters()]
    training_before = teacher.q_net.training
    late = OPDDQN("MultiInputPolicy", toy(), teacher=teacher, _init_setup_model=False, **SMALL)
    late._setup_model()
    assert late.teacher_net is not None  # the constructor's teacher is not dropped
    assert late.teacher_net is not teacher.q_net  # a frozen copy, not the caller's network
    assert [p.requires_grad for p in teacher.q_net.parameters()] == grads_before
    assert teacher.q_net.training == training_before
    data = batch(late)
    q_t = teacher.q_net.q_values(data.observations).gather(1, data.actions)
    q_copy = late.teacher_net.q_values(data.observations).gather(1, data.actions)
    th.testing.assert_close(q_copy, q_t)


def test_opd_teacher_errors(tmp_path: Path, teacher: OracleDQN) -> None:
    with pytest.raises(ValueError, match="must be an OracleDQN"):
        OPDDQN("MultiInputPolicy", toy(), teacher=BaselineDQN("MultiInputPolicy", toy(), **SMALL), **SMALL)
    other = OracleDQN("MultiInputPolicy", OracleHintBandit(n_contexts=8, n_actions=5), **SMALL)
    with pytest.raises(ValueError, match="action space"):
        OPDDQN("MultiInputPolicy", toy(), teacher=other, **SMALL)
    lonely = OPDDQN("MultiInputPolicy", toy(), **SMALL)
    with pytest.raises(ValueError, match="no teacher to distil from"):
        lonely.learn(100)
    with pytest.raises(ValueError, match="mu must be >= 0"):
        OPDDQN("MultiInputPolicy", toy(), teacher=teacher, mu=-1.0)


def test_opd_save_load_with_teacher_path(tmp_path: Path, teacher: OracleDQN) -> None:
    teacher.save(tmp_path / "teacher.zip")
    student = OPDDQN("MultiInputPolicy", toy(), teacher=tmp_path / "teacher.zip", **SMALL).learn(60)
    student.save(tmp_path / "student.zip")
    loaded = OPDDQN.load(tmp_path / "student.zip", env=toy())
    assert loaded.teacher_path == str(tmp_path / "teacher.zip") and loaded.mu == 10.0
    loaded.learn(60, reset_num_timesteps=False)  # reloads the teacher from its path
    assert loaded.teacher_net is not None


# ------------------------------------------------------------------------------- every method
@pytest.mark.parametrize("cls", [BaselineDQN, OracleDQN, SuphxDQN, VLOGDQN])
def test_save_load_and_masks(cls, tmp_path: Path) -> None:
    model = cls("MultiInputPolicy", MaskedHintEnv(), **SMALL)  # MaskedHintEnv raises on invalid actions
    model.learn(300)
    obs, _ = MaskedHintEnv().reset(seed=3)
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    loaded = cls.load(tmp_path / "m.zip", env=MaskedHintEnv())
    assert loaded.predict(obs, deterministic=True)[0] == before
    loaded.learn(100, reset_num_timesteps=False)
