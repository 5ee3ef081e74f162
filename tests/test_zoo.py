"""rl-zoo3 integration: the zoo's CLI trains CQN from zoo_configs/ and writes its usual log layout."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml

from sb3_c2f import ARSQ, CQN

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("algo", [CQN, ARSQ])
def test_zoo_configs_are_valid_yaml_with_known_keys(algo):
    zoo_keys = {"n_timesteps", "policy", "n_envs", "normalize", "frame_stack", "env_wrapper", "callback", "env_kwargs"}
    zoo_keys.add("demo_action_scaling")  # this project's key: the runner and sb3_c2f.zoo wrap the env
    config = yaml.safe_load((ROOT / "zoo_configs" / f"{algo.__name__.lower()}.yml").read_text())
    for env_id, hyperparams in config.items():
        kwargs = {k: v for k, v in hyperparams.items() if k not in zoo_keys}
        if "policy_kwargs" in hyperparams:
            # The zoo evaluates this string with torch as th and torch.nn as nn in scope.
            kwargs["policy_kwargs"] = eval(hyperparams["policy_kwargs"], {"th": th, "nn": th.nn})
            assert isinstance(kwargs["policy_kwargs"], dict)
        # Every other key is an argument: the constructor takes it (no env, no networks, as SB3's load does).
        model = algo(hyperparams.get("policy", "MlpPolicy"), None, _init_setup_model=False, **kwargs)
        assert {k: getattr(model, k) for k in ("gamma", "batch_size") if k in kwargs} == {
            k: kwargs[k] for k in ("gamma", "batch_size") if k in kwargs
        }, env_id


def test_zoo_train_writes_zoo_log_layout(tmp_path):
    cmd = [
        sys.executable, "-m", "sb3_c2f.zoo", "train", "--algo", "cqn", "--env", "C2F/FineReach-v0",
        "--demos", "2", "-n", "60", "--eval-freq", "30", "--eval-episodes", "2", "--seed", "0",
        "-params", "batch_size:8", "demo_batch_size:8", "policy_kwargs:dict(net_arch=[16])",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "cqn" / "C2F-FineReach-v0_1"
    assert (run_dir / "C2F-FineReach-v0.zip").exists()
    assert (run_dir / "C2F-FineReach-v0" / "config.yml").exists()
    evaluations = np.load(run_dir / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [30, 60]
    assert (tmp_path / "logs" / "demos" / "C2F_FineReach-v0_2.npz").exists()


D4RL_DATASETS = [f"{env}-{quality}" for env in ("hopper", "halfcheetah", "walker2d")
                 for quality in ("medium", "medium-replay", "medium-expert")]  # fmt: skip
D4RL_ENVS = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}


@pytest.mark.parametrize("dataset", D4RL_DATASETS)
def test_d4rl_configs_build_each_method_with_the_authors_settings(dataset):
    """Issue 24: zoo_configs/d4rl/<dataset>/{arsq,cqn}.yml (the ARSQ paper's per-dataset D4RL values) build their
    models on the Gymnasium env, every entry key an argument, the whole dataset as BC data, 1-step returns."""
    import gymnasium as gym

    from sb3_c2f.benchmark import algos
    from sb3_c2f.zoo import read_entry

    env_id = D4RL_ENVS[dataset.split("-")[0]]
    env = gym.make(env_id)
    levels_bins = set()
    for name, cls in (("arsq", ARSQ), ("cqn", CQN)):
        found = read_entry(ROOT / "zoo_configs" / "d4rl" / dataset / f"{name}.yml", env_id)
        assert found is not None and not found[1], f"{dataset}/{name}.yml has no {env_id} entry"
        entry = found[0]
        kwargs = algos.model_kwargs(name, entry, env.action_space, env.observation_space)
        # Narrow layers of the same depth: the orthogonal init of a 512 x (dims x 41 x 51) head takes seconds.
        depth = len(kwargs["policy_kwargs"]["net_arch"])
        kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], "net_arch": [16] * depth}
        model = cls(entry["policy"], env, **{**kwargs, "buffer_size": 2000})
        assert model.bc_data == "all" and model.n_steps == 1 and model.rl_coef == 1.0
        assert model.bc_coef == entry["bc_coef"] and model.bc_loss == entry["bc_loss"]
        levels_bins.add((model.policy.levels, model.policy.bins))
    assert levels_bins == {(2, 7) if dataset.startswith("hopper") else (1, 41)}  # one action grid for both methods
    # The BC-alone row: every episode is BC data, the width of ARSQ's network.
    found = read_entry(ROOT / "zoo_configs" / "d4rl" / dataset / "bc.yml", env_id)
    assert found is not None and not found[1], f"{dataset}/bc.yml has no {env_id} entry"
    kwargs = algos.model_kwargs("bc", found[0], env.action_space, env.observation_space)
    bc = algos.construct("bc", found[0]["policy"], env, kwargs, 1000, setup=False)
    assert bc.bc_data == "all" and bc.policy_kwargs["net_arch"] == [512, 512, 512]
    env.close()
