"""SB3 conformance of the coarse-to-fine algorithms (what SB3's own suite asks of an algorithm)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch as th
from conftest import TINY, TinyImageEnv
from gymnasium import spaces
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

import c2f_envs.toy as toy
from sb3_c2f import ARSQ, CQN

ALGOS = [CQN, ARSQ]


def tiny(**overrides):
    return {**TINY, **overrides}


def cnn_kwargs():
    return tiny(policy_kwargs={"net_arch": [16], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}})


@pytest.mark.parametrize("algo", ALGOS)
def test_learn_mlp(algo):
    model = algo("MlpPolicy", "Pendulum-v1", **tiny(), seed=0)
    model.learn(60)
    assert model._n_updates == 60 - TINY["learning_starts"]


@pytest.mark.parametrize("algo", ALGOS)
def test_learn_cnn(algo):
    model = algo("CnnPolicy", TinyImageEnv(), **cnn_kwargs(), seed=0)
    model.learn(30)
    assert model.policy.image_keys == [""]
    # VecTransposeImage made the space channel first; the buffer keeps uint8.
    assert model.replay_buffer.online.observations.dtype == np.uint8
    assert model.replay_buffer.online.observations.shape[1:] == (3, 36, 36)


@pytest.mark.parametrize("algo", ALGOS)
def test_learn_multi_input(algo):
    model = algo("MultiInputPolicy", TinyImageEnv(dict_obs=True), **cnn_kwargs(), seed=0)
    model.learn(30)
    assert sorted(model.policy.image_keys) == ["front", "wrist"]
    obs = model.env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1, 2)


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load_identical_predictions(algo, tmp_path):
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    model = algo("MlpPolicy", env, **tiny(), seed=0)
    model.learn(40)
    obs = env.reset()
    before = model.predict(obs, deterministic=True)[0]
    q_before = model.q_value(obs, before)
    model.save(tmp_path / "model")
    assert (tmp_path / "model.zip").exists()
    assert not list(tmp_path.glob("*.tmp"))
    loaded = algo.load(tmp_path / "model", env=env)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], before)
    np.testing.assert_allclose(loaded.q_value(obs, before), q_before, rtol=1e-6, atol=1e-7)
    loaded.learn(10, reset_num_timesteps=False)
    # Policy-only round trip.
    model.policy.save(tmp_path / "policy.pth")
    policy = type(model.policy).load(tmp_path / "policy.pth")
    np.testing.assert_allclose(policy.predict(obs, deterministic=True)[0], before)
    with pytest.raises(RuntimeError, match="bogus"):
        model.set_parameters({"policy": {"bogus": th.zeros(1)}}, exact_match=True)


@pytest.mark.parametrize("algo", ALGOS)
def test_replay_buffer_round_trip_keeps_demos(algo, tmp_path):
    demos = toy.fine_reach_demos(2)
    model = algo("MlpPolicy", "C2F/FineReach-v0", demonstrations=demos, **tiny())
    model.learn(30)
    n_demo, n_online = model.replay_buffer.n_demo_rows, model.replay_buffer.size()
    model.save_replay_buffer(tmp_path / "buffer")
    fresh = algo("MlpPolicy", "C2F/FineReach-v0", **tiny())
    fresh.load_replay_buffer(tmp_path / "buffer.pkl")
    assert fresh.replay_buffer.n_demo_rows == n_demo and fresh.replay_buffer.size() == n_online
    fresh.pretrain(3)


@pytest.mark.parametrize("algo", ALGOS)
def test_predict_shapes_containment_and_vectorised(algo):
    model = algo("MlpPolicy", "C2F/FineReach-v0", **tiny())
    obs = model.observation_space.sample()
    action, _ = model.predict(obs)
    assert action.shape == (2,) and model.action_space.contains(action)
    batch = np.stack([model.observation_space.sample() for _ in range(5)])
    actions, _ = model.predict(batch, deterministic=True)
    assert actions.shape == (5, 2)
    # Actions are centroids of the finest cell.
    np.testing.assert_allclose(model.policy.quantize(actions), actions, atol=1e-6)
    assert model.q_value(batch, actions).shape == (5,)


@pytest.mark.parametrize("algo", ALGOS)
def test_unscaled_action_bounds(algo):
    model = algo("CnnPolicy", TinyImageEnv(), **cnn_kwargs())
    action, _ = model.predict(model.observation_space.sample())
    assert np.all(np.abs(action) <= 2.0) and model.action_space.contains(action.astype(np.float32))


@pytest.mark.parametrize("algo", ALGOS)
def test_multi_env_gradient_steps_minus_one(algo):
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = algo("MlpPolicy", env, **tiny(learning_starts=0, gradient_steps=-1, train_freq=3))
    model.learn(60)
    # Each rollout collects train_freq steps per env; gradient_steps=-1 makes one update per transition.
    assert model._n_updates == 60
    assert model.replay_buffer.size() == 60


@pytest.mark.parametrize("algo", ALGOS)
def test_deterministic_with_seed(algo):
    def run():
        model = algo("MlpPolicy", "Pendulum-v1", **tiny(), seed=3)
        model.learn(50)
        obs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5]], dtype=np.float32)
        return model.predict(obs, deterministic=True)[0], model.replay_buffer.online.rewards[:50].copy()

    a1, r1 = run()
    a2, r2 = run()
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize("algo", ALGOS)
def test_mixed_precision_update_matches_fp32(algo):
    demos = toy.fine_reach_demos(3)
    models = [
        algo("MlpPolicy", "C2F/FineReach-v0", demonstrations=demos, mixed_precision=mixed, seed=0, **tiny())
        for mixed in (False, True)
    ]
    data = models[0].replay_buffer.sample(8, env=None)
    stats = [model._update(data) for model in models]
    for key in ("loss", "critic_loss", "q_mean"):
        assert stats[1][key].dtype == th.float32
        th.testing.assert_close(stats[1][key], stats[0][key], rtol=0.05, atol=1e-3)
    for p32, p16 in zip(models[0].policy.parameters(), models[1].policy.parameters(), strict=True):
        assert p16.dtype == th.float32
        th.testing.assert_close(p16, p32, rtol=0, atol=1e-3)


HAS_CXX = any(shutil.which(c) for c in ("g++", "clang++", "c++"))


@pytest.mark.skipif(not HAS_CXX, reason="torch.compile needs a C++ compiler")
# The compile mechanism (C2FPolicy) is shared: CQN's run checks it by default; ARSQ's own act graph (35-60 s of
# compiling on a cold cache) is checked by the slow run.
@pytest.mark.parametrize("algo", [CQN, pytest.param(ARSQ, marks=pytest.mark.slow)], ids=["CQN", "ARSQ"])
def test_compiled_acting_matches_eager(algo, tmp_path):
    model = algo("MlpPolicy", "C2F/FineReach-v0", **tiny(policy_kwargs={"net_arch": [16], "compile_acting": True}))
    with th.no_grad():  # away from the all-bins-tie of zero-initialised heads
        for p in model.policy.parameters():
            p.add_(0.3 * th.randn_like(p))
    model.learn(30)  # collects data through the compiled path
    obs = np.stack([model.observation_space.sample() for _ in range(4)])
    compiled = model.predict(obs, deterministic=True)[0]
    model.policy.compile_acting = False
    np.testing.assert_allclose(compiled, model.predict(obs, deterministic=True)[0], atol=1e-6)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model")
    assert loaded.policy.compile_acting
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], compiled, atol=1e-6)


def test_compile_acting_without_compiler_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("CXX", raising=False)
    monkeypatch.setattr("shutil.which", lambda name: None)
    model = CQN("MlpPolicy", "C2F/FineReach-v0", **tiny(policy_kwargs={"net_arch": [16], "compile_acting": True}))
    with pytest.raises(RuntimeError, match="C\\+\\+ compiler"):
        model.predict(model.observation_space.sample())


@pytest.mark.parametrize("algo", ALGOS)
def test_warm_up_actions_are_quantised(algo):
    model = algo("MlpPolicy", "Pendulum-v1", **tiny(learning_starts=30))
    model.learn(25)
    stored = model.replay_buffer.online.actions[:25]
    np.testing.assert_allclose(model.policy.quantize(stored), stored, atol=1e-6)


@pytest.mark.parametrize("algo", ALGOS)
def test_pretrain_on_fresh_model_and_logging(algo, tmp_path):
    demos = toy.fine_reach_demos(3)
    model = algo("MlpPolicy", "C2F/FineReach-v0", demonstrations=demos, tensorboard_log=str(tmp_path), **tiny())
    assert model.replay_buffer.n_demo_rows == sum(len(ep["actions"]) for ep in demos)
    model.pretrain(5, progress_bar=True, log_interval=5)
    assert model._n_updates == 5
    model.learn(40, progress_bar=True)
    assert any(tmp_path.rglob("events.out.tfevents*"))
    empty = algo("MlpPolicy", "C2F/FineReach-v0", **tiny())
    with pytest.raises(RuntimeError, match="needs data"):
        empty.pretrain(1)


@pytest.mark.parametrize("algo", ALGOS)
def test_eval_callback(algo, tmp_path):
    model = algo("MlpPolicy", "Pendulum-v1", **tiny())
    eval_env = make_vec_env("Pendulum-v1", n_envs=1)
    callback = EvalCallback(eval_env, eval_freq=20, n_eval_episodes=1, log_path=str(tmp_path), warn=False)
    model.learn(40, callback=callback)
    assert (tmp_path / "evaluations.npz").exists()


@pytest.mark.parametrize("algo", ALGOS)
def test_bad_inputs_give_clear_errors(algo):
    with pytest.raises(ValueError, match="Box action space"):
        algo("MlpPolicy", "CartPole-v1", **tiny())
    with pytest.raises(ValueError, match="CnnPolicy needs an image"):
        algo("CnnPolicy", "Pendulum-v1", **tiny())
    with pytest.raises(ValueError, match="MultiInputPolicy"):
        algo("MultiInputPolicy", "Pendulum-v1", **tiny())
    demos = toy.fine_reach_demos(1)
    with pytest.raises(ValueError, match="have shape"):
        algo("MlpPolicy", "Pendulum-v1", demonstrations=demos, **tiny())
    bad = [{**demos[0], "actions": demos[0]["actions"][:-1]}]
    with pytest.raises(ValueError, match="observations"):
        algo("MlpPolicy", "C2F/FineReach-v0", demonstrations=bad, **tiny())


@pytest.mark.parametrize("algo", ALGOS)
def test_infinite_action_bounds_error(algo):
    class Unbounded(TinyImageEnv):
        def __init__(self):
            super().__init__()
            self.action_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)

    with pytest.raises(ValueError, match="infinite bounds"):
        algo("CnnPolicy", DummyVecEnv([Unbounded]), **cnn_kwargs())


def test_faithful_defaults_of_both_algorithms():
    """Issue 8: the authors' released settings by default (CQN's C51 support [-2, 2]; the authors' loss
    normalisation; two dueling streams; episode sampling), except CQN's 3-step returns (the paper's: the
    released 1-step did worse on Meta-World button-press); ARSQ 1-step (soft targets)."""
    cqn = CQN("MlpPolicy", "C2F/FineReach-v0", **tiny())
    arsq = ARSQ("MlpPolicy", "C2F/FineReach-v0", **tiny())
    for model in (cqn, arsq):
        assert model.loss_normalization == "authors" and model.sampling == "episode"
        assert model.policy.trunk_dim == 64
        assert model.policy.optimizer.defaults["weight_decay"] == 0.1
    assert (cqn.n_steps, arsq.n_steps) == (3, 1) and cqn.replay_buffer.n_steps == 3
    assert (cqn.policy.v_min, cqn.policy.v_max) == (-2.0, 2.0)
    assert cqn.policy.critic.value_stream is not None and not cqn.policy.shared_dueling_body
    assert not arsq.policy.position_input and arsq.policy.backbone == "shared" and arsq.policy.dim_conditioning


@pytest.mark.parametrize("algo", ALGOS)
def test_shared_arguments_are_declared_once(algo):
    """CQN and ARSQ declare only their own arguments; the shared ones live in the base class."""
    import inspect

    from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm

    own = set(inspect.signature(algo.__init__).parameters) - {"self", "kwargs", "policy", "env", "learning_rate"}
    shared = set(inspect.signature(C2FOffPolicyAlgorithm.__init__).parameters)
    assert own & shared <= {"bc_margin", "bc_loss", "n_steps", "policy_kwargs"}  # defaults that differ per algorithm
    model = algo("MlpPolicy", "C2F/FineReach-v0", **tiny(tau=0.3, relabel_successes=False))
    assert model.tau == 0.3 and not model.relabel_successes
    with pytest.raises(TypeError):
        algo("MlpPolicy", "C2F/FineReach-v0", 1e-4, 3)  # algorithm arguments are keyword-only


def test_every_setting_has_one_default():
    """A setting forwarded from an algorithm to its base or its policy has its default in one place only:
    the bases and the policies take forwarded settings as required keywords (issue 23)."""
    import inspect

    from sb3_c2f.arsq.policies import ARSQPolicy
    from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm
    from sb3_c2f.common.policies import C2FPolicy
    from sb3_c2f.cqn.policies import CQNPolicy

    generic = {"self", "policy", "env", "policy_kwargs", "kwargs"}

    def params(cls: type) -> dict[str, inspect.Parameter]:
        return {k: v for k, v in inspect.signature(cls.__init__).parameters.items() if k not in generic}

    def defaulted(cls: type) -> set[str]:
        return {k for k, v in params(cls).items() if v.default is not inspect.Parameter.empty}

    for algo, policy in ((CQN, CQNPolicy), (ARSQ, ARSQPolicy)):
        for owner, forwarded_to in ((algo, C2FOffPolicyAlgorithm), (algo, policy), (policy, C2FPolicy)):
            twice = set(params(owner)) & defaulted(forwarded_to)
            assert not twice, f"{sorted(twice)} have defaults in both {owner.__name__} and {forwarded_to.__name__}"
    # The buffer keeps SB3's 1-step default for the SB3 algorithms; CQN and ARSQ always pass theirs.
    assert CQN("MlpPolicy", toy.FineReachEnv(), **TINY).replay_buffer.n_steps == 3
    assert ARSQ("MlpPolicy", toy.FineReachEnv(), **TINY).replay_buffer.n_steps == 1


@pytest.mark.parametrize("algo", [CQN, ARSQ])
def test_bc_data_all_puts_failed_episodes_into_the_demo_store(algo):
    good, bad = toy.fine_reach_demos(2)
    n_bad = len(bad["actions"])
    bad = {**bad, "terminations": np.zeros(n_bad, bool), "truncations": np.eye(n_bad, dtype=bool)[-1],
           "infos": {"is_success": np.zeros(n_bad, bool)}}  # fmt: skip
    rows = {
        mode: algo("MlpPolicy", toy.FineReachEnv(), demonstrations=[good, bad], bc_data=mode, **TINY).replay_buffer
        for mode in ("successes", "all")
    }
    assert rows["successes"].n_demo_rows == len(good["actions"])
    assert rows["all"].n_demo_rows == len(good["actions"]) + n_bad
    with pytest.raises(ValueError, match="bc_data must be one of"):
        algo("MlpPolicy", toy.FineReachEnv(), bc_data=True, **TINY)
