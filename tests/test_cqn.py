"""CQN-specific exact checks: critic head, teacher forcing against acting, loss pieces."""

import copy

import numpy as np
import pytest
import torch as th
from conftest import TINY, TinyImageEnv, grid_sample_shift
from stable_baselines3.common.logger import configure
from torch.nn import functional as F

import c2f_envs.toy as toy
from sb3_c2f import CQN
from sb3_c2f.common.distributional import project
from sb3_c2f.cqn.policies import CQNCritic, gather_bins


def random_critic(dueling=True, shared_dueling_body=False, trunk_dim=4) -> CQNCritic:
    th.manual_seed(0)
    critic = CQNCritic([6], trunk_dim, 2, 3, 5, 7, [16, 16], dueling=dueling, shared_dueling_body=shared_dueling_body)
    for p in critic.parameters():
        p.data.normal_()
    return critic


def stream_hidden(stream, feats, prev, one_hot):
    """The stream's MLP on ``[own trunk(features), centroids, level one-hot]``, written out."""
    t = stream.trunks(feats)
    return stream.body(th.cat([t.unsqueeze(1).expand(4, 3, t.shape[1]), prev, one_hot], dim=-1))


def test_two_dueling_streams_each_with_own_trunks():
    critic = random_critic()
    assert critic.value_stream is not None
    assert critic.value_stream.trunks is not critic.advantage_stream.trunks
    feats, prev = th.randn(4, 6), th.rand(4, 3, 2) * 2 - 1
    one_hot = th.eye(3).expand(4, 3, 3)
    out = critic(critic.embed(feats), prev, slice(None))
    adv = critic.advantage(stream_hidden(critic.advantage_stream, feats, prev, one_hot)).view(4, 3, 2, 5, 7)
    value = critic.value(stream_hidden(critic.value_stream, feats, prev, one_hot)).view(4, 3, 2, 1, 7)
    th.testing.assert_close(out, value + adv - adv.mean(dim=3, keepdim=True))  # few rows: on the outputs
    folded = critic(critic.embed(feats), prev, slice(None), critic.head_parameters())
    th.testing.assert_close(folded, out, atol=1e-4, rtol=1e-4)  # batches: the centring folded into the head
    many = th.randn(8, 6), th.rand(8, 3, 2) * 2 - 1  # 24 rows >= 16 hidden units: folded without being asked
    embedded = critic.embed(many[0])
    unfolded = critic.value(critic.value_stream.hidden(embedded[1], many[1], th.eye(3).expand(8, 3, 3)))
    adv = critic.advantage(critic.advantage_stream.hidden(embedded[0], many[1], th.eye(3).expand(8, 3, 3)))
    adv = adv.view(8, 3, 2, 5, 7)
    expected = unfolded.view(8, 3, 2, 1, 7) + adv - adv.mean(dim=3, keepdim=True)
    th.testing.assert_close(critic(embedded, many[1], slice(None)), expected, atol=1e-4, rtol=1e-4)


def test_shared_dueling_body_folded_head_equals_v_plus_a_minus_mean():
    critic = random_critic(shared_dueling_body=True)
    assert critic.value_stream is None
    feats, prev = th.randn(4, 6), th.rand(4, 3, 2) * 2 - 1
    one_hot = th.eye(3).expand(4, 3, 3)
    h = stream_hidden(critic.advantage_stream, feats, prev, one_hot)
    adv = critic.advantage(h).view(4, 3, 2, 5, 7)
    value = critic.value(h).view(4, 3, 2, 1, 7)
    expected = value + adv - adv.mean(dim=3, keepdim=True)
    embedded = critic.embed(feats)
    assert th.allclose(critic(embedded, prev, slice(None)), expected, atol=1e-4)  # few rows: on the outputs
    folded = critic(embedded, prev, slice(None), critic.head_parameters())
    assert th.allclose(folded, expected, atol=1e-4)  # batches: dueling folded into the head weights
    plain = random_critic(dueling=False)
    assert plain.value is None and plain.value_stream is None
    th.testing.assert_close(
        plain(plain.embed(feats), prev, slice(None)),
        plain.advantage(stream_hidden(plain.advantage_stream, feats, prev, one_hot)).view(4, 3, 2, 5, 7),
    )


def test_target_critic_is_a_whole_copy_and_uses_no_online_parameter():
    model = make_model(tau=0.25)
    policy = model.policy
    online_ids = {id(p) for p in policy.critic.parameters()}
    assert not online_ids & {id(p) for p in policy.critic_target.parameters()}
    # The trunks are part of each critic (and of its Polyak average), not of the shared extractor.
    assert any("trunks" in name for name, _ in policy.critic_target.named_parameters())
    assert not any("trunk" in name for name, _ in policy.features_extractor.named_parameters())
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(5)]))
    idx = th.randint(0, 5, (5, 3, 2))
    feats = policy.extract(obs).detach()
    before = policy.logits(feats, idx, target=True)
    with th.no_grad():
        for p in policy.critic.parameters():
            p.add_(1.0)
    th.testing.assert_close(policy.logits(feats, idx, target=True), before, rtol=0, atol=0)
    # And the autograd graph of a target pass reaches no parameter at all.
    policy.features_extractor.requires_grad_(True)
    assert not policy.logits(feats, idx, target=True).requires_grad


def test_deterministic_action_of_an_untrained_critic_breaks_exact_ties_uniformly():
    model = CQN("MlpPolicy", "C2F/FineReach-v0", **{**TINY, "seed": 0})  # zero heads: every bin ties
    obs = np.zeros((400, *model.observation_space.shape), dtype=np.float32)
    th.manual_seed(1)
    actions, _ = model.predict(obs, deterministic=True)
    first_level_bins = model.policy.c2f.encode(th.as_tensor(model.policy.scale_action(actions)))[:, 0]
    counts = th.bincount(first_level_bins.reshape(-1), minlength=5)
    assert counts.min() > 100  # ~160 of 800 per bin, not all bin 0 (an extreme action)
    th.manual_seed(1)
    again, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, again)  # seeded


def test_stochastic_ties_follow_the_authors_flat_rule():
    from sb3_c2f.common.c2f import pick_bins

    th.manual_seed(0)
    scores = th.tensor([[0.0, 5e-5, 2e-5, 0.0, 9e-5]]).expand(2000, 5)  # all within 1e-4: uniform
    assert th.bincount(pick_bins(scores, random_if_flat=True), minlength=5).min() > 300
    assert th.equal(pick_bins(scores, random_if_flat=False), th.full((2000,), 4))  # unique max
    near = th.tensor([[1.0, 1.0 - 5e-5, 0.0, 0.0, 0.0]]).expand(2000, 5)  # not flat: argmax only
    assert th.equal(pick_bins(near, random_if_flat=True), th.zeros(2000, dtype=th.long))


def make_model(**kwargs) -> CQN:
    model = CQN("MlpPolicy", "C2F/FineReach-v0", demonstrations=toy.fine_reach_demos(2), **{**TINY, **kwargs})
    for p in model.policy.critic.parameters():
        p.data.normal_(0, 0.5)
    return model


def test_teacher_forced_levels_match_the_acting_loop():
    model = make_model()
    policy = model.policy
    feats = policy.extract(th.as_tensor(np.stack([model.observation_space.sample() for _ in range(6)])))
    idx = policy.zoom_in(feats, random_if_flat=False)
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
    # atol: an entry near 0 differs by float32 summation order alone (CI saw 3e-8 on -2.8e-4)
    np.testing.assert_allclose(model.q_value(obs, actions), expected, rtol=1e-5, atol=1e-6)


def test_bc_loss_zero_without_demo_rows_and_positive_with():
    model = make_model()
    logits = th.randn(4, 3, 2, 5, 51)
    idx = th.randint(0, 5, (4, 3, 2))
    assert model._bc_loss(logits, idx, th.zeros(4, dtype=th.bool)).item() == 0.0
    assert model._bc_loss(logits, idx, th.tensor([True, False, True, False])).item() > 0.0
    model.bc_loss = "none"
    assert model._bc_loss(logits, idx, th.ones(4, dtype=th.bool)).item() == 0.0


def test_bc_loss_normalisation_matches_the_authors_formula():
    """Authors: per demo row the mean over (levels, dims, all B bins) of the margin and FOSD terms,
    the demo bin contributing m and 0, summed over demo rows and divided by their number."""
    model = make_model()
    g = th.Generator().manual_seed(0)
    logits = th.randn(5, 3, 2, 5, 51, generator=g)
    idx = th.randint(0, 5, (5, 3, 2), generator=g)
    is_demo = th.tensor([False, True, False, True, True])  # demo rows anywhere in the batch
    m, support = model.bc_margin, model.policy.support
    probs = F.softmax(logits, dim=-1)
    q = (probs * support).sum(-1)  # [N, L, D, B]
    cdf = probs.cumsum(-1)
    margin = th.zeros(5, 3, 2, 5)
    fosd = th.zeros(5, 3, 2, 5)
    for n in range(5):
        for lv in range(3):
            for d in range(2):
                a = idx[n, lv, d]
                for b in range(5):
                    margin[n, lv, d, b] = th.relu(m - (q[n, lv, d, a] - q[n, lv, d, b]))  # m on b == a
                    fosd[n, lv, d, b] = th.relu(cdf[n, lv, d, a] - cdf[n, lv, d, b]).sum()
    per_row = margin.mean(dim=(1, 2, 3)) + fosd.mean(dim=(1, 2, 3))
    expected = (per_row * is_demo).sum() / is_demo.sum()
    th.testing.assert_close(model._bc_loss(logits, idx, is_demo), expected)
    # The first version: mean over the B - 1 other bins only.
    model.loss_normalization = "mean"
    other = th.ones(5, 3, 2, 5, dtype=th.bool).scatter(-1, idx.unsqueeze(-1), False)
    legacy = ((margin * other).sum(dim=(1, 2, 3)) + (fosd * other).sum(dim=(1, 2, 3))) / (3 * 2 * 4)
    th.testing.assert_close(model._bc_loss(logits, idx, is_demo), (legacy * is_demo).sum() / is_demo.sum())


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
    for key in ("critic_loss", "bc_loss", "q_mean", "loss", "learning_rate", "target_clipped"):
        assert f"train/{key}" in header


def test_ablations_build_and_train():
    for kwargs in (
        {"distributional": False, "bc_loss": "margin"},
        {"dueling": False},
        {"shared_dueling_body": True},
        {"loss_normalization": "mean", "n_steps": 3},
        {"act_with": "online", "bc_loss": "fosd"},
        {"levels": 1, "bins": 7},
        {"mixed_precision": True},
    ):
        model = make_model(**kwargs)
        model.pretrain(2)
        action, _ = model.predict(model.observation_space.sample(), deterministic=True)
        assert action.shape == (2,)


def plain_logits(critic, features, level, centroid):
    """One level of a two-stream critic written out: each stream's trunks and MLP, heads, ``V + A - mean_bins(A)``."""
    n, levels = features.shape[0], critic.levels
    one_hot = th.eye(levels)[level].expand(n, levels)
    adv_stream, value_stream = critic.advantage_stream, critic.value_stream
    h_adv = adv_stream.body(th.cat([adv_stream.trunks(features), centroid, one_hot], -1))
    h_value = value_stream.body(th.cat([value_stream.trunks(features), centroid, one_hot], -1))
    adv = critic.advantage(h_adv).view(n, critic.action_dim, critic.bins, critic.num_atoms)
    value = critic.value(h_value).view(n, critic.action_dim, 1, critic.num_atoms)
    return value + adv - adv.mean(dim=2, keepdim=True)  # [N, D, B, atoms]


def plain_cqn_loss(model, policy, data):
    """The CQN loss of one batch with ``policy``'s networks, without the update's shortcuts: DrQ-v2's
    grid_sample shift, one critic call per level (teacher forcing by an explicit zoom), the target's
    zoom-in by argmax. The BC term is ``model._bc_loss``, checked against the authors' formula above."""
    bins, support = policy.bins, policy.support
    keys = policy.image_keys

    def shifted(observations):  # rounded: the bilinear weights at pixel centres are 1 up to float error
        return {k: grid_sample_shift(v).round() if k in keys else v for k, v in observations.items()}

    obs, next_obs = shifted(data.observations), shifted(data.next_observations)
    features, next_features = policy.extract(obs), policy.extract(next_obs)
    act_idx = policy.c2f.encode(data.actions)  # [N, L, D]
    n, levels, dims = act_idx.shape
    logits, next_logits = [], []
    low, width = th.full((n, dims), -1.0), th.full((n, dims), 2.0)
    next_low, next_width = low.clone(), width.clone()
    for level in range(levels):
        logits.append(plain_logits(policy.critic, features, level, low + width / 2))
        width = width / bins
        low = low + act_idx[:, level] * width
        with th.no_grad():
            q = F.softmax(plain_logits(policy.critic, next_features, level, next_low + next_width / 2), -1) @ support
            top2 = q.topk(2, dim=-1).values
            assert (top2[..., 0] - top2[..., 1] > 1e-4).all()  # no near-flat bins: no random tie-break
            chosen = q.argmax(-1)
            target_logits = plain_logits(policy.critic_target, next_features, level, next_low + next_width / 2)
            next_logits.append(target_logits.gather(2, chosen.view(n, dims, 1, 1).expand(-1, -1, 1, support.numel())))
            next_width = next_width / bins
            next_low = next_low + chosen * next_width
    logits = th.stack(logits, 1)  # [N, L, D, B, atoms]
    next_probs = F.softmax(th.stack(next_logits, 1).squeeze(3), -1)  # [N, L, D, atoms]
    discount = (data.discounts * (1 - data.dones)).view(n, 1, 1).expand(n, levels, dims).reshape(-1)
    reward = data.rewards.view(n, 1, 1).expand(n, levels, dims).reshape(-1)
    target = project(next_probs.reshape(-1, support.numel()), support, reward, discount).view(n, levels, dims, -1)
    taken = logits.gather(3, act_idx.view(n, levels, dims, 1, 1).expand(-1, -1, -1, 1, support.numel())).squeeze(3)
    rl_loss = -(target * F.log_softmax(taken, -1)).sum(-1).mean()
    return model.rl_coef * rl_loss + model.bc_coef * model._bc_loss(logits, act_idx, data.is_demo)


def test_pixel_update_equals_a_plain_reference_update_on_a_fixed_batch():
    """The update's shortcuts (integer-crop shift on uint8, teacher forcing in one pass, trunks once
    per observation, gathers) change no loss and no gradient."""
    model = CQN(
        "MultiInputPolicy",
        TinyImageEnv(dict_obs=True, size=20),
        **{
            **TINY,
            "learning_starts": 40,
            "policy_kwargs": {"net_arch": [16], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}},
        },
        seed=0,
    )
    model.set_logger(configure(None, []))
    model.learn(40)  # fills the buffer, no update
    for p in model.policy.critic.parameters():
        p.data.normal_(0, 0.5)  # no flat bins, heads not zero
    model.policy.critic_target.load_state_dict(model.policy.critic.state_dict())
    for p in model.policy.critic_target.parameters():
        p.data.add_(0.1 * th.randn_like(p))  # a target that differs from the online critic
    data = model.replay_buffer.sample(8)
    data = data._replace(is_demo=th.arange(8) % 3 == 0)  # BC rows among them
    assert data.observations["front"].dtype == th.uint8
    reference = copy.deepcopy(model.policy)
    th.manual_seed(7)
    loss = model._update(data)["loss"]
    th.manual_seed(7)  # the same shifts
    expected = plain_cqn_loss(model, reference, data)
    expected.backward()
    th.testing.assert_close(loss, expected.detach(), rtol=1e-5, atol=1e-6)
    params = [*model.policy.features_extractor.parameters(), *model.policy.critic.parameters()]
    ref_params = [*reference.features_extractor.parameters(), *reference.critic.parameters()]
    for p, r in zip(params, ref_params, strict=True):  # to 1e-4 of each gradient's largest entry
        th.testing.assert_close(p.grad, r.grad, rtol=1e-4, atol=1e-4 * r.grad.abs().max().item())


def test_precision_a_seeded_short_run_resolves_targets_to_the_finest_level():
    """Issue 27's regression guard: the one-step ``C2F/Precision-v0`` in one dimension (tolerance 0.03,
    so only the finest of three levels of 5 bins hits reliably; one level hits at most 19% of targets).

    With a small network and 300 BC-dominated updates on 500 exact demos the defaults reach 0.995 here
    (seed 0); the authors' bias-free trunks (``trunk_bias=False``), which see only the sign of a 1-D
    target, reached 0.15 with the same run, and 1 x 5 0.16 (600 updates).
    """
    import gymnasium as gym

    th.manual_seed(0)
    env = gym.make(toy.PRECISION_ID, dim=1)
    model = CQN(
        "MlpPolicy",
        env,
        demonstrations=toy.precision_demos(500, seed=100_000, dim=1),
        batch_size=32,
        demo_batch_size=32,
        learning_rate=1e-3,
        policy_kwargs={"net_arch": [64, 64]},
        seed=0,
    )
    model.pretrain(300)
    wins = 0
    for i in range(200):
        obs, _ = env.reset(seed=i)
        action, _ = model.predict(obs, deterministic=True)
        wins += bool(env.step(action)[4]["is_success"])
    assert wins / 200 >= 0.9, wins / 200


def test_critic_streams_start_orthogonal_and_heads_at_zero():
    """The authors' init: orthogonal stream layers, zero heads (every bin starts level, acting uniformly random)."""
    critic = CQNCritic(part_dims=[5], action_dim=2, levels=3, bins=41, num_atoms=11, net_arch=[16, 16], trunk_dim=8)
    for stream in (critic.advantage_stream, critic.value_stream):
        for layer in (m for m in stream.modules() if isinstance(m, th.nn.Linear)):
            w = layer.weight.detach()
            rows = w if w.shape[0] <= w.shape[1] else w.T
            assert th.allclose(rows @ rows.T, th.eye(rows.shape[0]), atol=1e-5)
    for head in (critic.advantage, critic.value):
        assert not head.weight.any() and not head.bias.any()


def test_a_c51_support_the_demo_returns_lie_far_outside_is_refused():
    # Dense rewards on the sparse support: the returns reach about 100x v_max and every target would be clipped.
    demos = toy.fine_reach_demos(2)
    dense = [{**ep, "rewards": np.full_like(ep["rewards"], 10.0)} for ep in demos]
    with pytest.raises(ValueError, match=r"CQN's C51 support \(v_min, v_max\) \[-2, 2\] does not cover"):
        CQN("MlpPolicy", "C2F/FineReach-v0", demonstrations=dense, **TINY)
    model = CQN("MlpPolicy", "C2F/FineReach-v0", demonstrations=demos, **TINY)  # the sparse returns fit
    rows = (model.replay_buffer.size(), model.replay_buffer.n_demo_rows)
    assert rows[1] > 0
    with pytest.raises(ValueError, match="Set v_min/v_max to cover the returns"):
        model.add_demonstrations(dense)
    assert (model.replay_buffer.size(), model.replay_buffer.n_demo_rows) == rows  # nothing of it added
    # A scalar critic has no support to fit.
    CQN("MlpPolicy", "C2F/FineReach-v0", demonstrations=dense, distributional=False, bc_loss="margin", **TINY)


def test_update_reports_the_share_of_target_mass_the_support_clips():
    model = make_model()  # support [-2, 2], gamma < 1
    data = model.replay_buffer.sample(8, env=None)
    # r = 10: every r + gamma^n z >= 10 - 2 lies above v_max = 2; r = 0: gamma^n z stays inside.
    high = model._update(data._replace(rewards=th.full_like(data.rewards, 10.0)))["target_clipped"]
    zero = model._update(data._replace(rewards=th.zeros_like(data.rewards)))["target_clipped"]
    assert th.isclose(high, th.tensor(1.0)) and zero == 0
    assert "target_clipped" not in make_model(distributional=False, bc_loss="margin")._update(data)
