"""The offline objectives against hand-computed formulas."""

from __future__ import annotations

import math

import pytest
import torch as th
import torch.nn.functional as F

from sb3_vlog.common.masking import INVALID_Q
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline import BCObjective, CQLObjective, cql_term, make_objective, make_offline_model


def test_cql_term_matches_hand_formula() -> None:
    q = th.tensor([[1.0, 2.0, 3.0], [0.0, -1.0, 4.0]])
    a = th.tensor([[0], [2]])
    # row 0: log(e^1 + e^2 + e^3) - 1; row 1: log(e^0 + e^-1 + e^4) - 4
    rows = [math.log(math.exp(1) + math.exp(2) + math.exp(3)) - 1, math.log(1 + math.exp(-1) + math.exp(4)) - 4]
    assert cql_term(q, a).item() == pytest.approx(sum(rows) / 2, rel=1e-6)
    masks = th.tensor([[True, False, True], [False, True, True]])
    legal = [math.log(math.exp(1) + math.exp(3)) - 1, math.log(math.exp(-1) + math.exp(4)) - 4]
    assert cql_term(q, a, masks).item() == pytest.approx(sum(legal) / 2, rel=1e-6)
    # never negative: logsumexp >= every entry
    assert cql_term(th.randn(64, 54), th.randint(0, 54, (64, 1))).item() > 0


def test_cql_loss_is_td_plus_regularizer_plus_alpha_cql(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("vlog", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    data = selfplay.sample(16)
    for over in ("all", "legal"):
        objective = CQLObjective(alpha=0.7, logsumexp_over=over)
        th.manual_seed(1)
        out = objective(model, data)
        th.manual_seed(1)  # the same posterior samples
        terms = model.value_terms(data, with_target=True)
        q, a = terms.q_values, data.actions
        td = 0.5 * (q.gather(1, a) - terms.target).pow(2).mean()
        q_lse = q.masked_fill(~data.action_masks, -math.inf) if over == "legal" else q
        cql = (th.logsumexp(q_lse, dim=1) - q.gather(1, a).squeeze(1)).mean()
        beta_kl = model.beta * terms.logs["kl"]
        assert out.loss.item() == pytest.approx((td + beta_kl + 0.7 * cql).item(), rel=1e-5)
        assert out.logs["cql_term"].item() == pytest.approx(cql.item(), rel=1e-5)
    # the masked logsumexp is smaller (fewer terms in the sum)
    assert out.logs["cql_term"] < CQLObjective(logsumexp_over="all")(model, data).logs["cql_term"]


def test_bc_loss_is_cross_entropy_plus_kl_over_n_actions(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("vlog", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    model.beta_coef.log_beta.data.fill_(math.log(0.5))  # a beta large enough to matter
    data = selfplay.sample(16)
    for over in ("legal", "all"):
        th.manual_seed(2)
        out = BCObjective(logits_over=over)(model, data)
        th.manual_seed(2)
        terms = model.value_terms(data, with_target=False)
        assert terms.target is None
        logits = terms.q_values.masked_fill(~data.action_masks, INVALID_Q) if over == "legal" else terms.q_values
        ce = F.cross_entropy(logits, data.actions.reshape(-1))
        expected = ce + 0.5 * terms.logs["kl"] / 54
        assert out.loss.item() == pytest.approx(expected.item(), rel=1e-5)
        assert out.logs["bc_loss"].item() == pytest.approx(ce.item(), rel=1e-5)


def test_bc_on_deterministic_method_is_plain_cross_entropy(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    data = selfplay.sample(8)
    out = BCObjective(logits_over="all")(model, data)
    q = model.q_net.q_values(data.observations)
    assert out.loss.item() == pytest.approx(F.cross_entropy(q, data.actions.reshape(-1)).item(), rel=1e-5)


def test_objective_errors(selfplay: MahjongDataset, small: dict) -> None:
    with pytest.raises(ValueError, match="unknown offline objective"):
        make_objective("dqn")
    with pytest.raises(ValueError, match="takes"):
        make_objective("bc", cql_alpha=1.0)
    with pytest.raises(ValueError, match="cql_alpha"):
        CQLObjective(alpha=-1)
    with pytest.raises(ValueError, match="bc_logits_over"):
        BCObjective(logits_over="some")  # type: ignore[arg-type]
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, device="cpu")
    data = selfplay.sample(4)
    illegal = (~data.action_masks).float().argmax(dim=1, keepdim=True)  # an illegal action of each record
    bad = data._replace(actions=illegal)
    with pytest.raises(ValueError, match="outside their legal mask"):
        BCObjective()(model, bad)
    with pytest.raises(ValueError, match="outside their legal mask"):
        CQLObjective(logsumexp_over="legal")(model, bad)
    BCObjective(logits_over="all")(model, bad)  # unmasked: any action is a class


@pytest.mark.parametrize("objective", ["cql", "bc"])
def test_distributional_models_are_refused_with_a_clear_error(objective: str) -> None:
    from sb3_vlog import VLOGQRDQN
    from sb3_vlog.envs.toy import OracleHintBandit
    from sb3_vlog.offline.objectives import make_objective

    model = VLOGQRDQN("MultiInputPolicy", OracleHintBandit(), policy_kwargs=dict(hidden_size=16, n_quantiles=4))
    with pytest.raises(ValueError, match="needs one Q-value per action; VLOGQRDQN"):
        make_objective(objective).check_model(model)
