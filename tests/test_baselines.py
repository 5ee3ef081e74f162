"""sb3_c2f.baselines: the BC-alone control of the head-to-head (issue 22)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import c2f_envs.toy as toy
from sb3_c2f.baselines import BC


def small_bc(**kwargs):
    return BC("MlpPolicy", toy.PRECISION_ID, demonstrations=toy.precision_demos(64), batch_size=32,
              policy_kwargs={"net_arch": [32, 32]}, seed=0, **kwargs)  # fmt: skip


def test_bc_data_holds_every_demo_transition_with_actions_in_unit_space():
    model = small_bc()
    demos = toy.precision_demos(64)
    assert model.n_demo_rows == 64
    np.testing.assert_allclose(model._demo_obs, np.concatenate([ep["observations"][:-1] for ep in demos]))
    # The env's bounds are [-1, 1]: scaled actions equal the recorded ones (up to float32 rounding).
    np.testing.assert_allclose(model._demo_actions, np.concatenate([ep["actions"] for ep in demos]), atol=1e-6)


def test_pretrain_minimises_the_mse_between_the_actor_and_the_demo_actions():
    model = small_bc()
    obs = th.as_tensor(model._demo_obs)
    target = th.as_tensor(model._demo_actions)

    def mse():
        with th.no_grad():
            return float(((model.actor(obs) - target) ** 2).mean())

    before = mse()
    model.pretrain(300)
    assert mse() < 0.1 * before and model.n_bc_updates == 300


def test_learn_changes_nothing_so_the_curve_is_flat_and_save_load_round_trips(tmp_path):
    model = small_bc()
    model.pretrain(20)
    weights = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(30)
    assert model.num_timesteps == 30
    assert all(th.equal(weights[k], v) for k, v in model.policy.state_dict().items())
    model.save(tmp_path / "bc.zip")
    loaded = BC.load(tmp_path / "bc.zip")
    obs = np.random.default_rng(0).uniform(-0.8, 0.8, (16, 3)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert loaded.n_bc_updates == 20 and loaded.n_demo_rows == 0  # demos are data, not saved with the model


def test_bc_runs_on_several_envs_and_refuses_to_train_without_demos():
    env = make_vec_env(toy.PRECISION_ID, n_envs=2, seed=0)
    model = BC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(10)
    with pytest.raises(RuntimeError, match="no demonstrations"):
        model.pretrain(1)
    model.add_demonstrations(toy.precision_demos(4))
    model.pretrain(2)


def test_cbc_is_cqn_with_bc_only_trained_offline_and_flat_online():
    from sb3_c2f import CQN
    from sb3_c2f.baselines import CBC

    kwargs = {"demonstrations": toy.precision_demos(32, dim=1), "batch_size": 8, "demo_batch_size": 8,
              "policy_kwargs": {"net_arch": [16]}, "seed": 0}  # fmt: skip
    import gymnasium as gym

    env = gym.make(toy.PRECISION_ID, dim=1)
    model = CBC("MlpPolicy", env, offline_updates=5, **kwargs)
    assert isinstance(model, CQN) and model.rl_coef == 0.0
    with pytest.raises(ValueError, match="rl_coef=0"):
        CBC("MlpPolicy", env, rl_coef=0.1, **kwargs)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.pretrain()
    assert model._n_updates == 5
    trained = {k: v.clone() for k, v in model.policy.state_dict().items()}
    assert any(not th.equal(before[k], v) for k, v in trained.items())
    model.learn(20)
    assert model._n_updates == 5 and all(th.equal(trained[k], v) for k, v in model.policy.state_dict().items())


def runner_model(algo, **policy_kwargs):
    """``algo`` built as the benchmark runner builds it, with 4 precision demos in its demo store."""
    import gymnasium as gym

    from sb3_c2f.benchmark import algos

    kwargs = ", ".join(f"{k}={v!r}" for k, v in {"net_arch": [16], **policy_kwargs}.items())
    config = {"policy": "MlpPolicy", "learning_starts": 0, "batch_size": 8, "policy_kwargs": f"dict({kwargs})"}
    return algos.build_model(algo, gym.make(toy.PRECISION_ID), config, toy.precision_demos(4), seed=0, budget=40)


def test_td3bc_bc_term_is_the_mse_on_the_demo_rows_only():
    model = runner_model("td3bc")
    th.manual_seed(0)
    obs, actions = th.rand(6, 3) * 2 - 1, th.rand(6, 3) * 2 - 1
    is_demo = th.tensor([1, 0, 1, 0, 0, 1], dtype=th.bool)
    loss, stats = model.actor_loss(obs, actions, is_demo)
    with th.no_grad():
        pi = model.actor(obs)
        q = model.critic.q1_forward(obs, pi)
    bc = ((pi[is_demo] - actions[is_demo]) ** 2).mean()  # by hand: demo rows, every action dimension
    th.testing.assert_close(stats["bc_loss"], bc)
    th.testing.assert_close(stats["lambda"], 2.5 / q.abs().mean())
    th.testing.assert_close(loss.detach(), -2.5 / q.abs().mean() * q.mean() + bc)
    everywhere = ((pi - actions) ** 2).mean()  # the mutation: BC over all rows
    assert not th.isclose(stats["bc_loss"], everywhere)
    _, no_demos = model.actor_loss(obs, actions, th.zeros(6, dtype=th.bool))
    assert no_demos["bc_loss"] == 0


def test_td3bc_trains_on_the_runner_demo_buffer_and_refuses_a_buffer_without_demo_flags():
    from stable_baselines3.common.buffers import ReplayBuffer

    from sb3_c2f.baselines import TD3BC

    model = runner_model("td3bc")
    model.learn(30)
    assert model._n_updates > 0
    plain = TD3BC("MlpPolicy", toy.PRECISION_ID, learning_starts=0, batch_size=4, replay_buffer_class=ReplayBuffer,
                  policy_kwargs={"net_arch": [8]})  # fmt: skip
    with pytest.raises(TypeError, match="flags demo rows"):
        plain.learn(6)


def test_drqv2plus_actor_loss_has_the_bc_term_on_demo_rows_only():
    model = runner_model("drqv2plus", num_atoms=11)
    th.manual_seed(0)
    obs, actions = th.rand(6, 3) * 2 - 1, th.rand(6, 3) * 2 - 1
    is_demo = th.tensor([1, 0, 1, 0, 0, 1], dtype=th.bool)
    loss, stats = model.actor_loss(obs, actions, is_demo)
    with th.no_grad():
        mu = model.actor(obs)
        q = model.q_values(model.critic(obs, mu)).min(dim=1).values
    bc = ((mu[is_demo] - actions[is_demo]) ** 2).sum(-1).mean()  # the authors': summed over dims, mean over demos
    th.testing.assert_close(stats["bc_loss"], bc)
    th.testing.assert_close(loss.detach(), -q.mean() + 1.0 * bc)
    assert not th.isclose(stats["bc_loss"], ((mu - actions) ** 2).sum(-1).mean())  # mutation: BC on every row


def test_drqv2plus_critic_target_is_the_c51_projection_cqn_uses(monkeypatch):
    from sb3_c2f.baselines import drqv2plus
    from sb3_c2f.common import distributional

    model = runner_model("drqv2plus", num_atoms=11)
    assert drqv2plus.project is distributional.project  # one implementation for both algorithms
    calls = []

    def spy(*args):
        calls.append(args)
        return distributional.project(*args)

    monkeypatch.setattr(drqv2plus, "project", spy)
    batch = model.replay_buffer.sample(8)
    th.manual_seed(1)
    target = model.critic_target_distribution(batch)
    ((probs, support, rewards, discounts),) = calls
    assert target.shape == (len(batch.rewards), 11) and th.allclose(target.sum(-1), th.ones(len(target)))
    th.testing.assert_close(support, th.linspace(-2.0, 2.0, 11))
    th.testing.assert_close(discounts, ((1 - batch.dones) * batch.discounts).view(-1))
    th.testing.assert_close(rewards, batch.rewards.view(-1))
    # By hand: the head with the smaller expected value at (s', mu'(s') + clipped noise) is the one projected.
    th.manual_seed(1)
    with th.no_grad():
        noise = batch.actions.clone().normal_(0, 0.01).clamp(-0.3, 0.3)
        next_actions = (model.actor_target(batch.next_observations) + noise).clamp(-1, 1)
        heads = [th.softmax(z, -1) for z in model.critic_target(batch.next_observations, next_actions)]
    means = th.stack([h @ support for h in heads], dim=1)
    expected = th.where((means[:, 0] <= means[:, 1]).unsqueeze(-1), heads[0], heads[1])
    th.testing.assert_close(probs, expected)


def test_drqv2plus_learns_saves_and_loads(tmp_path):
    import gymnasium as gym

    from sb3_c2f.baselines import DrQV2Plus

    model = runner_model("drqv2plus", num_atoms=11)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    loaded = DrQV2Plus.load(tmp_path / "m.zip", env=gym.make(toy.PRECISION_ID))
    obs = np.random.default_rng(0).uniform(-0.8, 0.8, (5, 3)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert loaded.policy.num_atoms == 11 and loaded.bc_lambda == 1.0


def test_rlpd_has_layernorm_critic_ensembles_rlpd_entropy_and_a_random_pair_in_its_target(monkeypatch):
    from sb3_c2f.baselines import RLPD

    model = runner_model("rlpd", n_critics=6)
    assert isinstance(model, RLPD) and model.critic.n_critics == 6
    assert model.target_entropy == -3 / 2  # -|A| / 2
    assert any(isinstance(m, th.nn.LayerNorm) for m in model.critic.q_networks[0])
    drawn = []
    real = th.randperm

    def spy(n, **kwargs):
        drawn.append(n)
        return real(n, **kwargs)

    monkeypatch.setattr(th, "randperm", spy)
    model.learn(5)
    assert drawn and set(drawn) == {6}  # one draw among the 6 critics per update
    with pytest.raises(ValueError, match="num_min_qs"):
        RLPD("MlpPolicy", toy.PRECISION_ID, num_min_qs=7, policy_kwargs={"net_arch": [8], "n_critics": 6})


def pixel_model(algo, **config):
    """``algo`` from pixels as the runner builds it (MultiInputPolicy, tiny encoder) with 2 recorded demos."""
    from conftest import TinyImageEnv

    from c2f_envs.demos import record_episode
    from sb3_c2f.benchmark import algos

    rng = np.random.default_rng(0)
    env = TinyImageEnv(dict_obs=True, size=20)
    demos = [record_episode(env, s, rng.uniform(-2, 2, (10, 2)).astype(np.float32)) for s in range(2)]
    extra = ", num_atoms=11" if algo == "drqv2plus" else ""
    entry = {
        "policy": "MultiInputPolicy", "batch_size": 8,
        "policy_kwargs": f"dict(net_arch=[16]{extra}, features_extractor_kwargs=dict(cnn_channels=(4, 4, 4, 4)))",
        **config,
    }  # fmt: skip
    model = algos.build_model(algo, TinyImageEnv(dict_obs=True, size=20), entry, demos, 0, 40, bc_data="all")
    return model, env


def test_drqv2plus_from_pixels_encodes_once_and_only_the_critic_trains_the_encoder(tmp_path):
    """The authors' pixel update: one encoder shared by actor, critic and targets; each batch encoded once
    (observations with gradients, next observations without); the critic's loss trains it through its own
    optimizer, the actor's loss never reaches it; save/load keeps the encoder and its optimizer."""
    from stable_baselines3.common.logger import configure

    from sb3_c2f.baselines import DrQV2Plus, DrQV2PlusPixelPolicy
    from sb3_c2f.common.networks import C2FFeaturesExtractor

    model, env = pixel_model("drqv2plus", learning_starts=0)
    policy = model.policy
    assert isinstance(policy, DrQV2PlusPixelPolicy) and isinstance(policy.encoder, C2FFeaturesExtractor)
    encoder = {id(p) for p in policy.encoder.parameters()}
    assert {id(p) for g in policy.encoder_optimizer.param_groups for p in g["params"]} == encoder
    for net in (policy.actor, policy.critic, policy.actor_target, policy.critic_target):
        assert not encoder & {id(p) for p in net.parameters()}  # read through, not owned
    assert isinstance(policy.encoder_optimizer, th.optim.AdamW)
    assert policy.encoder_optimizer.defaults["weight_decay"] == 0.1
    calls = []
    policy.encoder.register_forward_hook(lambda m, i, o: calls.append(o.requires_grad))
    before = {k: v.clone() for k, v in policy.encoder.state_dict().items()}
    model.set_logger(configure(None, []))
    model.train(gradient_steps=1, batch_size=8)
    assert calls == [True, False]  # observations with gradients, next observations without
    assert any(not th.equal(before[k], v) for k, v in policy.encoder.state_dict().items())
    # The actor's loss, on the features detached, leaves no gradient on the encoder.
    batch = model.replay_buffer.sample(8)
    features, _ = model.encoded(batch)
    policy.encoder.zero_grad(set_to_none=True)
    loss, _ = model.actor_loss(features.detach(), batch.actions, batch.is_demo)
    loss.backward()
    assert all(p.grad is None for p in policy.encoder.parameters())
    model.learn(20)
    model.save(tmp_path / "m.zip")
    loaded = DrQV2Plus.load(tmp_path / "m.zip", env=env)
    obs = model.env.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    saved, restored = model.policy.encoder_optimizer.state_dict(), loaded.policy.encoder_optimizer.state_dict()
    assert saved["state"].keys() == restored["state"].keys() and len(saved["state"]) > 0


def test_drqv2plus_pixel_batches_are_randomly_shifted_before_encoding(monkeypatch):
    from sb3_c2f.baselines import drqv2plus

    model, _ = pixel_model("drqv2plus", learning_starts=0)
    seen = []

    def spy(observations, keys, pad=4):
        seen.append((sorted(keys), observations["front"].dtype))
        return observations

    monkeypatch.setattr(drqv2plus, "augment_observations", spy)
    model.encoded(model.replay_buffer.sample(4))
    assert seen == [(["front", "wrist"], th.uint8)] * 2  # obs and next obs, shifted as uint8 images
    model.augment_images = False
    model.encoded(model.replay_buffer.sample(4))
    assert len(seen) == 2


def test_pixel_policies_refuse_the_wrong_observation_space():
    from conftest import TinyImageEnv

    from sb3_c2f.baselines import BC, DrQV2Plus

    for cls in (DrQV2Plus, BC):
        with pytest.raises(ValueError, match="CnnPolicy needs an image"):
            cls("CnnPolicy", "Pendulum-v1")
        with pytest.raises(ValueError, match="MultiInputPolicy needs a Dict"):
            cls("MultiInputPolicy", "Pendulum-v1")
        with pytest.raises(ValueError, match="MultiInputPolicy"):  # SB3's own check
            cls("MlpPolicy", TinyImageEnv(dict_obs=True, size=20))


def test_bc_from_pixels_has_cqns_encoder_shifts_the_demo_images_and_round_trips(tmp_path, monkeypatch):
    from sb3_c2f.baselines import BC, bc
    from sb3_c2f.common.networks import C2FFeaturesExtractor, augment_observations

    model, env = pixel_model("bc", offline_updates=3)
    assert isinstance(model.actor.features_extractor, C2FFeaturesExtractor)
    assert model._demo_obs["front"].shape == (20, 3, 20, 20) and model._demo_obs["front"].dtype == np.uint8
    seen = []

    def spy(observations, keys, pad=4):
        seen.append((sorted(keys), observations["front"].dtype))
        return augment_observations(observations, keys, pad)

    monkeypatch.setattr(bc, "augment_observations", spy)
    model.pretrain()
    assert seen == [(["front", "wrist"], th.uint8)] * 3
    model.save(tmp_path / "bc.zip")
    loaded = BC.load(tmp_path / "bc.zip", env=env)
    obs = model.env.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_drqv2plus_cnn_policy_learns_from_a_plain_image_space_on_two_envs():
    from conftest import TinyImageEnv

    from sb3_c2f import DemoReplayBuffer
    from sb3_c2f.baselines import DrQV2Plus

    env = make_vec_env(lambda: TinyImageEnv(size=20), n_envs=2)
    model = DrQV2Plus("CnnPolicy", env, learning_starts=5, batch_size=4,
                      replay_buffer_class=DemoReplayBuffer, buffer_size=100, seed=0,
                      policy_kwargs={"net_arch": [16], "num_atoms": 11,
                                     "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}})  # fmt: skip
    model.learn(16)
    assert model._n_updates > 0 and model.replay_buffer.online.observations.dtype == np.uint8
    action, _ = model.predict(model.env.reset(), deterministic=True)
    assert action.shape == (2, 2)
