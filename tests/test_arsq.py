"""ARSQ: theorem 4.3 numerically, teacher forcing against acting, losses, presets and ablation switches."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch as th
from conftest import TINY
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

import c2f_envs.toy as toy
from sb3_c2f import ARSQ
from sb3_c2f.arsq.policies import AdvantageEnsemble, ARSQPolicy, ValueEnsemble
from sb3_c2f.common.buffers import DemoReplayBufferSamples


def make_model(
    levels: int = 2, bins: int = 3, dim: int = 2, alpha: float = 0.5, noise: float | None = None, **kwargs
) -> ARSQ:
    """A tiny ARSQ on FineReach with random (non-zero) heads, so that advantages differ across bins.

    Parameters are perturbed by ``noise`` (default: ``alpha``) so that no bin takes all the mass.
    """
    kwargs = {**TINY, "seed": 0, **kwargs}
    model = ARSQ("MlpPolicy", toy.FineReachEnv(dim=dim), levels=levels, bins=bins, alpha=alpha, **kwargs)
    th.manual_seed(0)
    with th.no_grad():
        for net in (model.advantage_net, model.advantage_net_target, model.value_net, model.value_net_target):
            for p in net.parameters():
                p.add_((alpha if noise is None else noise) * th.randn_like(p))
    return model


def obs_batch(model: ARSQ, n: int) -> th.Tensor:
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(n, *model.observation_space.shape)).astype(np.float32)
    return th.as_tensor(obs)


def greedy_gaps(model: ARSQ, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Per position, how far the taken bin's advantage is below the best bin's: ``[P, N]`` (0 for a greedy action).

    Advantages are ``min_i A_i`` of the acting networks, teacher-forced on ``actions`` (env units).
    """
    policy = model.policy
    with th.no_grad():
        obs_tensor, _ = policy.obs_to_tensor(obs)
        indices = policy.c2f.encode(th.as_tensor(policy.scale_action(actions)))
        adv = policy.advantages(policy.extract(obs_tensor), indices, target=policy.act_with == "target")
        adv = adv.min(dim=0).values  # [P, N, B]
        taken = adv.gather(-1, policy.position_bins(indices).unsqueeze(-1)).squeeze(-1)
        return (adv.max(dim=-1).values - taken).numpy()


def all_joint_indices(levels: int, bins: int, dim: int) -> th.Tensor:
    """Every joint action as bin indices, ``[B ** (L * D), L, D]``."""
    combos = th.tensor(list(itertools.product(range(bins), repeat=levels * dim)))
    return combos.view(-1, levels, dim)


@pytest.mark.parametrize("alpha", [0.001, 0.01, 0.5])
def test_heads_are_normalised_theorem_4_3_condition(alpha):
    model = make_model(levels=3, bins=5, dim=2, alpha=alpha)
    policy = model.policy
    obs = obs_batch(model, 16)
    idx = th.randint(0, 5, (16, 3, 2))
    with th.no_grad():
        features = policy.extract(obs)
        adv32 = policy.advantages(features, idx)  # [E, P, N, B]
        # The identity itself, free of float32 rounding (|u| * eps / alpha is ~1e-3 at alpha = 0.001).
        policy.advantage_net.double()
        adv = policy.advantages(features.double(), idx)
    assert adv.shape == (2, 6, 16, 5)
    # The advantages really differ across bins (not a trivially uniform head).
    assert (adv.max(-1).values - adv.min(-1).values).min() > 0.1 * alpha
    sums = th.exp(adv / alpha).sum(-1)
    th.testing.assert_close(sums, th.ones_like(sums), atol=1e-10, rtol=0)
    assert (adv <= 0).all()
    # float32, as trained: within the rounding of A / alpha.
    tol = 8 * th.finfo(th.float32).eps * adv.abs().max().item() / alpha
    sums32 = th.exp(adv32.double() / alpha).sum(-1)
    assert (sums32 - 1).abs().max() <= tol
    th.testing.assert_close(adv32.double(), adv, atol=1e-4, rtol=1e-5)


def test_q_value_is_v_plus_sum_of_advantages():
    model = make_model(levels=2, bins=3, dim=2)
    policy = model.policy
    obs = obs_batch(model, 8)
    actions = th.rand(8, 2) * 2 - 1
    with th.no_grad():
        features = policy.extract(obs)
        idx = policy.c2f.encode(actions)
        adv = policy.advantages(features, idx)
        values = policy.value_net(features)  # [E, N]
        order = [(0, 0), (0, 1), (1, 0), (1, 1)]  # levels outer, dimensions inner
        taken = th.tensor(
            [[[adv[i, p, r, idx[r, lv, dm]] for r in range(8)] for p, (lv, dm) in enumerate(order)] for i in range(2)]
        )
        expected = values + taken.sum(1)
        th.testing.assert_close(policy.q_values(obs, actions), expected)
        th.testing.assert_close(policy.q_value(obs, actions), expected.min(0).values)
    # The algorithm-level q_value takes env units: FineReach's bounds are [-1, 1].
    np.testing.assert_allclose(
        model.q_value(obs.numpy(), actions.numpy()), expected.min(0).values.numpy(), rtol=1e-5, atol=1e-6
    )


@pytest.mark.parametrize(
    "levels,bins,dim,dims_outer", [(2, 2, 2, False), (2, 2, 2, True), (1, 3, 3, False), (2, 3, 1, False)]
)
def test_joint_action_probabilities_sum_to_one(levels, bins, dim, dims_outer):
    model = make_model(levels=levels, bins=bins, dim=dim, alpha=0.3, dims_outer=dims_outer)
    policy = model.policy
    joint = all_joint_indices(levels, bins, dim)
    n_obs = 3
    obs = obs_batch(model, n_obs).repeat_interleave(len(joint), dim=0)
    idx = joint.repeat(n_obs, 1, 1)
    actions = policy.c2f.decode(idx)
    with th.no_grad():
        # The acting distribution softmax(min(A1, A2) / alpha), one joint action at a time, teacher-forced.
        probs = policy.action_log_prob(obs, actions).double().exp().view(n_obs, -1)
        # Each network on its own: exp(sum_p A_i / alpha) is a distribution (theorem 4.3).
        adv = policy.advantages(policy.extract(obs), idx)
        per_net = th.exp(policy.taken_advantages(adv, idx).double().sum(1) / policy.alpha).view(2, n_obs, -1)
    assert probs.shape[1] == bins ** (levels * dim)
    th.testing.assert_close(probs.sum(-1), th.ones(n_obs, dtype=th.float64), atol=1e-5, rtol=0)
    th.testing.assert_close(per_net.sum(-1), th.ones(2, n_obs, dtype=th.float64), atol=1e-5, rtol=0)
    assert probs.max() < 0.999  # not a degenerate point mass (the sums above would then be trivially 1)


@pytest.mark.parametrize("dims_outer", [False, True])
@pytest.mark.parametrize("target", [False, True])
def test_deterministic_acting_is_argmax_of_teacher_forced_advantages(dims_outer, target):
    model = make_model(levels=3, bins=5, dim=3, alpha=0.01, dims_outer=dims_outer)
    policy = model.policy
    obs = obs_batch(model, 32)
    with th.no_grad():
        features = policy.extract(obs)
        idx = policy.act(features, target=target, deterministic=True)
        adv = policy.advantages(features, idx, target=target).min(0).values  # [P, N, B]
    assert th.equal(adv.argmax(-1), policy.position_bins(idx))


@pytest.mark.parametrize("dims_outer", [False, True])
def test_lookahead_acting_is_the_same_function(dims_outer):
    """Evaluating positions ahead changes the speed only: same argmax, same samples for the same seed."""
    model = make_model(levels=2, bins=3, dim=3, alpha=0.05, dims_outer=dims_outer)
    policy = model.policy
    features = policy.extract(obs_batch(model, 64))
    actions = {}
    with th.no_grad():
        for lookahead in (0, 1, 2, 5):
            policy.lookahead = lookahead
            th.manual_seed(3)
            actions[lookahead] = (policy.act(features, deterministic=True), policy.act(features, deterministic=False))
    for lookahead in (1, 2, 5):
        assert th.equal(actions[lookahead][0], actions[0][0])
        assert th.equal(actions[lookahead][1], actions[0][1])
    assert not th.equal(actions[0][1], actions[0][0])  # sampling is not the argmax everywhere
    with pytest.raises(ValueError, match="lookahead"):
        ARSQ("MlpPolicy", toy.FineReachEnv(dim=2), **{**TINY, "policy_kwargs": {"lookahead": -1}})


@pytest.mark.parametrize(("activation", "layer_norm"), [(nn.SiLU, True), (nn.Tanh, False)])
def test_batched_and_per_member_paths_are_the_same_function(activation, layer_norm):
    """Acting uses the batched ensemble path, training the per-member one: they must agree."""
    th.manual_seed(0)
    net = AdvantageEnsemble([5], None, 2, 4, 3, [8, 16, 8], activation, layer_norm, position_input=True)
    values = ValueEnsemble([5], None, [8, 8], activation, layer_norm)
    with th.no_grad():
        for p in (*net.parameters(), *values.parameters()):
            p.add_(0.3 * th.randn_like(p))
        features, centroids, positions = th.randn(6, 5), th.rand(3, 6, 2), th.tensor([0, 2, 3])
        u = net(net.features_part(features), centroids, positions)  # per member
        pre = net.features_part(features).unsqueeze(1) + (centroids @ net.in_weight[:, 5:7].unsqueeze(1))
        pre = pre + net.in_weight[:, 7:].index_select(1, positions).unsqueeze(2)
        hidden = net.body(pre.flatten(1, 2)).view(2, 3, 6, 8)
        batched = hidden @ net.head_weight.index_select(1, positions) + net.head_bias.index_select(1, positions)
        th.testing.assert_close(u, batched)
        v_batched = (values.body(features @ values.in_weight) @ values.head_weight).squeeze(-1) + values.head_bias
        th.testing.assert_close(values(features), v_batched)


def test_position_order_follows_dims_outer_switch():
    plain = ARSQ("MlpPolicy", toy.FineReachEnv(dim=2), levels=2, **TINY)
    assert plain.policy._order == [(0, 0), (0, 1), (1, 0), (1, 1)]
    swapped = ARSQ(
        "MlpPolicy",
        toy.FineReachEnv(dim=2),
        levels=2,
        dims_outer=True,
        bc_loss="bc-v",
        demonstrations=toy.fine_reach_demos(1),
        **TINY,
    )
    assert swapped.policy._order == [(0, 0), (1, 0), (0, 1), (1, 1)]
    swapped.learn(30)
    assert swapped._n_updates == 10 and np.isfinite(swapped.logger.name_to_value["train/bc_loss"])


def test_sampling_follows_softmax_of_min_advantage():
    model = make_model(levels=1, bins=2, dim=2, alpha=0.5, noise=0.1)
    policy = model.policy
    policy.act_with = "online"
    obs = obs_batch(model, 1)
    joint = all_joint_indices(1, 2, 2)
    with th.no_grad():
        expected = policy.action_log_prob(obs.repeat(len(joint), 1), policy.c2f.decode(joint)).exp()
        th.manual_seed(1)
        samples = policy.act(policy.extract(obs.repeat(20_000, 1)), target=False, deterministic=False)
    codes = samples[:, 0, 0] * 2 + samples[:, 0, 1]  # same order as itertools.product
    freq = th.bincount(codes, minlength=4).float() / len(codes)
    assert expected.min() > 0.05  # every joint action has visible mass
    th.testing.assert_close(freq, expected, atol=0.015, rtol=0)


@pytest.mark.parametrize("normalization", ["authors", "mean"])
def test_bc_losses_match_the_paper_formulas(normalization):
    """Eq. 15 (margin) and eq. 22 (BC-v) per demo row and position, then normalised: the authors sum
    over positions and average the margin over the B - 1 other bins and over demo rows (D4RL
    sqar.py); "mean" averages over positions and demo rows and sums the margin over the other bins."""
    model = make_model(levels=2, bins=3, dim=2, bc_margin=-0.05, loss_normalization=normalization)
    policy = model.policy
    obs = obs_batch(model, 10)
    idx = th.randint(0, 3, (10, 2, 2))
    is_demo = th.tensor([True, False, True, False, True, True, False, True, True, False])  # anywhere
    demo_rows = [r for r in range(10) if is_demo[r]]
    n_demo, n_pos = len(demo_rows), 4
    with th.no_grad():
        adv = policy.advantages(policy.extract(obs), idx)  # [E, P, N, B]
        demo_bins = policy.position_bins(idx)  # [P, N]
        eq15, eq22 = 0.0, 0.0
        for i, p, r in itertools.product(range(2), range(n_pos), demo_rows):
            a, k = adv[i, p, r], demo_bins[p, r]
            others = th.cat([a[:k], a[k + 1 :]])
            margin = th.clamp(others - a[k], min=-0.05)
            bc_v = th.clamp(th.logsumexp(others, 0) - a[k], min=-0.05)
            if normalization == "authors":
                eq15 += margin.mean() / n_demo
                eq22 += bc_v / n_demo
            else:
                eq15 += margin.sum() / (n_pos * n_demo)
                eq22 += bc_v / (n_pos * n_demo)
        th.testing.assert_close(model._bc_loss(adv, idx, is_demo), eq15)
        model.bc_loss = "bc-v"
        th.testing.assert_close(model._bc_loss(adv, idx, is_demo), eq22)
        model.bc_loss = "none"
        assert model._bc_loss(adv, idx, is_demo) == 0
    with pytest.raises(ValueError, match="bc_loss"):
        ARSQ("MlpPolicy", "C2F/FineReach-v0", bc_loss="fosd", **TINY)
    with pytest.raises(ValueError, match="loss_normalization"):
        ARSQ("MlpPolicy", "C2F/FineReach-v0", loss_normalization="paper", **TINY)


def test_update_encodes_once_per_observation_and_updates_ema_targets():
    demos = toy.fine_reach_demos(2)
    model = ARSQ("MlpPolicy", "C2F/FineReach-v0", demonstrations=demos, tau=0.3, **TINY)
    policy = model.policy
    model.learn(25)
    seen = []
    handle = policy.features_extractor.register_forward_hook(lambda m, inp, out: seen.append(out.shape[0]))
    before_v = [p.clone() for p in model.value_net_target.parameters()]
    before_a = [p.clone() for p in model.advantage_net_target.parameters()]
    model.train(gradient_steps=1, batch_size=8)
    handle.remove()
    # obs and next_obs: two extractor calls of one batch each (16 = 8 online + 8 demo rows), none per position.
    assert seen == [16, 16]
    for new, old, online in [
        *zip(model.value_net_target.parameters(), before_v, model.value_net.parameters(), strict=True),
        *zip(model.advantage_net_target.parameters(), before_a, model.advantage_net.parameters(), strict=True),
    ]:
        th.testing.assert_close(new, 0.7 * old + 0.3 * online)
    assert model.logger.name_to_value["train/demo_fraction"] >= 0.5  # the demo half, and flagged online rows
    assert np.isfinite(model.logger.name_to_value["train/critic_loss"])


def test_td_target_uses_min_of_value_targets():
    model = make_model(levels=1, bins=2, dim=2, rl_coef=1.0, bc_loss="none")
    policy = model.policy
    obs = obs_batch(model, 4)
    with th.no_grad():
        v_targ = policy.values(policy.extract(obs), target=True)
    assert not th.allclose(v_targ[0], v_targ[1])
    # A one-row batch whose next state is obs[0], with gamma^n = 0.5 and no termination.
    data = DemoReplayBufferSamples(
        observations=obs[:1],
        actions=th.zeros(1, 2),
        next_observations=obs[:1],
        dones=th.zeros(1, 1),
        rewards=th.full((1, 1), 0.25),
        discounts=th.full((1, 1), 0.5),
        is_demo=th.zeros(1, dtype=th.bool),
    )
    with th.no_grad():
        q = policy.q_values(obs[:1], th.zeros(1, 2))[:, 0]
    y = 0.25 + 0.5 * v_targ[:, 0].min()
    stats = model._update(data)
    # Authors' normalisation: the squared error without 1/2, summed over the two pairs.
    th.testing.assert_close(stats["critic_loss"], ((q - y) ** 2).sum())


def test_dense_state_preset_and_save_load(tmp_path):
    model = ARSQ.dense_state("MlpPolicy", "C2F/FineReach-v0", **{**TINY, "policy_kwargs": {"net_arch": [16, 16, 16]}})
    policy = model.policy
    assert (policy.alpha, policy.levels, policy.bins, policy.act_with) == (0.01, 2, 7, "online")
    assert isinstance(policy.optimizer, th.optim.Adam) and not isinstance(policy.optimizer, th.optim.AdamW)
    assert isinstance(policy.features_extractor, FlattenExtractor)
    assert any(isinstance(m, nn.Tanh) for m in policy.advantage_net.modules())
    assert not any(isinstance(m, nn.LayerNorm | nn.SiLU) for m in policy.modules())
    assert (model.tau, model.rl_coef, model.bc_margin, model.learning_rate) == (0.005, 1.0, -1.0, 3e-4)
    assert ARSQ.DENSE_STATE_PRESET["policy_kwargs"]["net_arch"] == [512, 512, 512]  # the override did not leak
    model.learn(30)
    model.observation_space.seed(0)
    obs = np.stack([model.observation_space.sample() for _ in range(4)])
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "dense")
    loaded = ARSQ.load(tmp_path / "dense")
    saved, restored = model.policy.state_dict(), loaded.policy.state_dict()
    assert saved.keys() == restored.keys() and all(th.equal(saved[k], restored[k]) for k in saved)
    # Same weights, same function: the same actions get the same values from both models.
    after = loaded.predict(obs, deterministic=True)[0]
    for acts in (before, after):
        np.testing.assert_allclose(loaded.q_value(obs, acts), model.q_value(obs, acts), rtol=1e-5, atol=1e-6)
    # A greedy choice between two bins whose advantages agree to the last bits may still flip (a matmul's
    # rounding depends on threads and memory alignment), and a flip early in the sequence changes every later
    # position. So each model's greedy action must be greedy for the other one too, position by position, up
    # to rounding: its bin's advantage (teacher-forced on that action) is the best bin's.
    for judge, acts in itertools.product((model, loaded), (before, after)):
        assert greedy_gaps(judge, obs, acts).max() <= 1e-5
    assert isinstance(loaded.policy.optimizer, th.optim.Adam) and loaded.policy.alpha == 0.01
    assert isinstance(loaded.policy, ARSQPolicy)


def test_act_with_target_or_online():
    model = make_model(levels=2, bins=5, dim=2, alpha=0.01)
    obs = obs_batch(model, 16)
    policy = model.policy
    with th.no_grad():
        online = policy.c2f.decode(policy.act(policy.extract(obs), target=False, deterministic=True))
        target = policy.c2f.decode(policy.act(policy.extract(obs), target=True, deterministic=True))
        policy.act_with = "target"
        assert th.equal(policy._predict(obs, deterministic=True), target)
        policy.act_with = "online"
        assert th.equal(policy._predict(obs, deterministic=True), online)
    assert not th.equal(online, target)  # the perturbed targets differ from the online networks
    with pytest.raises(ValueError, match="act_with"):
        ARSQ("MlpPolicy", "C2F/FineReach-v0", act_with="ema", **TINY)


@pytest.mark.parametrize("plain_logsumexp", [False, True])
def test_update_gradients_hold_no_subnormal_floats(monkeypatch, plain_logsumexp):
    """Issue 15: at alpha = 0.001, spread advantages made softmax weights like exp(-90) and gradients
    below fp32's smallest normal, which x86 CPUs multiply 10-100x slower, so every update got slower
    as training spread the advantages. The floored logsumexp forms none; the plain one (control) does."""
    import sb3_c2f.arsq.policies as arsq_policies

    logsumexp = th.logsumexp if plain_logsumexp else arsq_policies.floored_logsumexp
    tensors: list[th.Tensor] = []

    def recording_logsumexp(x: th.Tensor, *args, **kwargs) -> th.Tensor:
        # Records the gradient that reaches the heads' outputs (u / alpha) and what the head weights meet.
        out = logsumexp(x, *args, **kwargs)
        if x.requires_grad:
            x.register_hook(tensors.append)
            out.register_hook(tensors.append)
        return out

    monkeypatch.setattr(arsq_policies, "floored_logsumexp", recording_logsumexp)
    demos = toy.fine_reach_demos(2)
    model = make_model(levels=3, bins=5, alpha=0.001, noise=0.3, demonstrations=demos)
    model.learn(25)  # fills the buffer and sets up the logger
    tensors.clear()
    model.train(gradient_steps=1, batch_size=8)
    tensors += [p.grad for p in model.policy.parameters() if p.grad is not None]
    assert len(tensors) > 2
    n_subnormal = sum(int(((t != 0) & (t.abs() < th.finfo(t.dtype).tiny)).sum()) for t in tensors)
    if plain_logsumexp:
        assert n_subnormal > 0
    else:
        assert n_subnormal == 0


def test_every_network_and_target_owns_its_trunks():
    model = make_model(levels=2, bins=3, dim=2, alpha=0.1)
    policy = model.policy
    nets = (policy.value_net, policy.value_net_target, policy.advantage_net, policy.advantage_net_target)
    assert all(net.trunks.trunk_dim == 64 for net in nets)
    assert not any("trunk" in name for name, _ in policy.features_extractor.named_parameters())
    online = {id(p) for net in nets[::2] for p in net.parameters()}
    assert not online & {id(p) for net in nets[1::2] for p in net.parameters()}
    obs, idx = obs_batch(model, 5), th.randint(0, 3, (5, 2, 2))
    with th.no_grad():
        features = policy.extract(obs)
        before = (policy.values(features, target=True), policy.advantages(features, idx, target=True))
        for net in nets[::2]:
            for p in net.parameters():
                p.add_(1.0)
        after = (policy.values(features, target=True), policy.advantages(features, idx, target=True))
    for b, a in zip(before, after, strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)  # no online parameter in a target pass
    # The EMA covers the trunks: a target trunk moves towards its online one.
    model.tau = 0.5
    target_trunk = policy.value_net_target.trunks.weights[0].clone()
    model.learn(25)
    model.train(1, 8)
    assert not th.equal(policy.value_net_target.trunks.weights[0], target_trunk)


def test_untrained_deterministic_acting_breaks_exact_ties_uniformly():
    model = ARSQ("MlpPolicy", toy.FineReachEnv(dim=2), levels=2, bins=5, **{**TINY, "seed": 0})  # zero heads
    features = model.policy.extract(obs_batch(model, 500))
    th.manual_seed(2)
    with th.no_grad():
        idx = model.policy.act(features, deterministic=True)
    assert th.bincount(idx[:, 0].reshape(-1), minlength=5).min() > 130  # ~200 per bin, not all bin 0
    th.manual_seed(2)
    with th.no_grad():
        assert th.equal(model.policy.act(features, deterministic=True), idx)  # seeded


def test_position_input_switch():
    authors = make_model(levels=2, bins=3, dim=2)
    legacy = make_model(levels=2, bins=3, dim=2, policy_kwargs={"net_arch": [16, 16], "position_input": True})
    n_in = authors.policy.advantage_net.in_weight.shape[1]
    assert legacy.policy.advantage_net.in_weight.shape[1] == n_in + 4  # + one-hot of the 4 positions
    for model in (authors, legacy):
        features = model.policy.extract(obs_batch(model, 16))
        with th.no_grad():
            idx = model.policy.act(features, deterministic=True)
            adv = model.policy.advantages(features, idx).min(0).values
        assert th.equal(adv.argmax(-1), model.policy.position_bins(idx))


@pytest.mark.parametrize(
    "ablation",
    [
        {"dim_conditioning": False},
        {"backbone": "level"},
        {"backbone": "separate"},
        {"backbone": "level", "dim_conditioning": False},
    ],
)
def test_ablations_act_by_their_teacher_forced_advantages(ablation):
    """w/o Dim Cond., Level Shared and Separate (section 5.4): deterministic acting is the argmax of
    the teacher-forced advantages on its own choice, and the conditioning and backbones are as named."""
    model = make_model(levels=2, bins=3, dim=3, alpha=0.05, policy_kwargs={"net_arch": [16, 16], **ablation})
    policy = model.policy
    features = policy.extract(obs_batch(model, 32))
    with th.no_grad():
        idx = policy.act(features, deterministic=True)
        adv = policy.advantages(features, idx).min(0).values
        assert th.equal(adv.argmax(-1), policy.position_bins(idx))
        sampled = policy.act(features, deterministic=False)
    assert not th.equal(sampled, idx)
    groups = {"shared": 1, "level": 2, "separate": 6}[ablation.get("backbone", "shared")]
    assert policy.advantage_net.n_groups == groups
    assert policy.advantage_net.in_weight.shape[0] == 2 * groups
    if not ablation.get("dim_conditioning", True):
        # Every position of level l sees all dimensions refined up to level l - 1 only.
        assert policy.refined.tolist() == [[0, 0, 0]] * 3 + [[1, 1, 1]] * 3
    if groups > 1:
        # Each backbone serves its own positions only: perturbing group 0's members moves group 0 alone.
        obs_idx = th.randint(0, 3, (8, 2, 3))
        with th.no_grad():
            before = policy.advantages(features[:8], obs_idx)
            policy.advantage_net.in_weight[:2].add_(1.0)
            after = policy.advantages(features[:8], obs_idx)
        moved = (after - before).abs().amax(dim=(0, 2, 3)) > 0
        assert moved.tolist() == [p in policy.advantage_net._positions_of_group[0] for p in range(6)]
    model.learn(25)
    model.train(2, 8)


def test_plain_ablation_is_one_level_without_dimension_conditioning():
    """Plain (section 5.4): no coarse-to-fine (one level of B ** L bins) and no dimension conditioning."""
    model = make_model(levels=1, bins=9, dim=2, alpha=0.05, policy_kwargs={"net_arch": [16], "dim_conditioning": False})
    policy = model.policy
    assert policy.n_positions == 2 and policy.refined.tolist() == [[0, 0], [0, 0]]
    model.learn(25)
    model.train(2, 8)
    with pytest.raises(ValueError, match="dims_outer"):
        make_model(levels=2, bins=3, dims_outer=True, policy_kwargs={"dim_conditioning": False})
    with pytest.raises(ValueError, match="backbone"):
        make_model(policy_kwargs={"backbone": "per-dim"})
