"""CQN-specific exact checks: critic head, teacher forcing against acting, loss pieces."""

import numpy as np
import torch as th
from conftest import TINY
from stable_baselines3.common.logger import configure
from torch.nn import functional as F

import c2f_envs.toy as toy
from sb3_c2f import CQN
from sb3_c2f.cqn.policies import CQNCritic, gather_bins


def random_critic(dueling=True) -> CQNCritic:
    th.manual_seed(0)
    critic = CQNCritic(6, 2, 3, 5, 7, [16, 16], dueling=dueling)
    for p in critic.parameters():
        p.data.normal_()
    return critic


def test_folded_dueling_head_equals_v_plus_a_minus_mean():
    critic = random_critic()
    feats, prev = th.randn(4, 6), th.rand(4, 3, 2) * 2 - 1
    out = critic(feats, prev, slice(None))
    one_hot = th.eye(3).expand(4, 3, 3)
    h = critic.body(th.cat([feats.unsqueeze(1).expand(4, 3, 6), prev, one_hot], dim=-1))
    adv = critic.advantage(h).view(4, 3, 2, 5, 7)
    value = critic.value(h).view(4, 3, 2, 1, 7)
    expected = value + adv - adv.mean(dim=3, keepdim=True)
    assert th.allclose(out, expected, atol=1e-4)  # few rows: dueling applied to the outputs
    folded = critic(feats, prev, slice(None), critic.head_parameters())
    assert th.allclose(folded, expected, atol=1e-4)  # batches: dueling folded into the head weights
    plain = random_critic(dueling=False)
    assert th.allclose(
        plain(feats, prev, slice(None)),
        plain.advantage(plain.body(th.cat([feats.unsqueeze(1).expand(4, 3, 6), prev, one_hot], -1))).view(
            4, 3, 2, 5, 7
        ),
        atol=1e-5,
    )


def make_model(**kwargs) -> CQN:
    model = CQN("MlpPolicy", "C2F/FineReach-v0", demonstrations=toy.fine_reach_demos(2), **{**TINY, **kwargs})
    for p in model.policy.critic.parameters():
        p.data.normal_(0, 0.5)
    return model


def test_teacher_forced_levels_match_the_acting_loop():
    model = make_model()
    policy = model.policy
    feats = policy.extract(th.as_tensor(np.stack([model.observation_space.sample() for _ in range(6)])))
    idx = policy.zoom_in(feats, random_ties=False)
    q_all = policy.q_from_logits(policy.logits(feats, idx))  # [N, L, D, B]
    # Greedy zoom-in picks the argmax at every level of the teacher-forced pass on its own choice.
    assert th.equal(q_all.argmax(-1), idx)


def test_q_value_is_mean_over_dims_of_finest_expected_q():
    model = make_model()
    obs = np.stack([model.observation_space.sample() for _ in range(3)])
    actions = np.random.uniform(-1, 1, size=(3, 2)).astype(np.float32)
    policy = model.policy
    with th.no_grad():
        feats = policy.extract(th.as_tensor(obs))
        idx = policy.c2f.encode(th.as_tensor(actions))
        probs = F.softmax(gather_bins(policy.logits(feats, idx), idx), dim=-1)[:, -1]  # [N, D, atoms]
        expected = (probs * policy.support).sum(-1).mean(-1).numpy()
    np.testing.assert_allclose(model.q_value(obs, actions), expected, rtol=1e-5)


def test_bc_loss_zero_without_demo_rows_and_positive_with():
    model = make_model()
    logits = th.randn(4, 3, 2, 5, 51)
    idx = th.randint(0, 5, (4, 3, 2))
    assert model._bc_loss(logits, idx, th.zeros(4, dtype=th.bool)).item() == 0.0
    assert model._bc_loss(logits, idx, th.tensor([True, False, True, False])).item() > 0.0
    model.bc_loss = "none"
    assert model._bc_loss(logits, idx, th.ones(4, dtype=th.bool)).item() == 0.0


def test_update_moves_target_by_polyak_and_logs(tmp_path):
    model = make_model(tau=0.5)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.pretrain(1)
    before = [p.clone() for p in model.policy.critic_target.parameters()]
    model.pretrain(1)
    online = list(model.policy.critic.parameters())
    for b, t, o in zip(before, model.policy.critic_target.parameters(), online, strict=True):
        assert th.allclose(t, 0.5 * b + 0.5 * o, atol=1e-6)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("train/critic_loss", "train/bc_loss", "train/q_mean", "train/loss", "train/learning_rate"):
        assert key in header


def test_ablations_build_and_train():
    for kwargs in (
        {"distributional": False, "bc_loss": "margin"},
        {"dueling": False},
        {"act_with": "online", "bc_loss": "fosd"},
        {"levels": 1, "bins": 7},
        {"mixed_precision": True},
    ):
        model = make_model(**kwargs)
        model.pretrain(2)
        action, _ = model.predict(model.observation_space.sample(), deterministic=True)
        assert action.shape == (2,)
