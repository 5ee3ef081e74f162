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
from sb3_c2f.benchmark.algos import init_params

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("algo", [CQN, ARSQ])
def test_zoo_configs_are_valid_yaml_with_known_keys(algo):
    params = set(init_params(algo))  # follows **kwargs into the shared base class
    zoo_keys = {"n_timesteps", "policy", "n_envs", "normalize", "frame_stack", "env_wrapper", "callback", "env_kwargs"}
    zoo_keys.add("demo_action_scaling")  # this project's key: the runner and sb3_c2f.zoo wrap the env
    config = yaml.safe_load((ROOT / "zoo_configs" / f"{algo.__name__.lower()}.yml").read_text())
    for env_id, hyperparams in config.items():
        unknown = set(hyperparams) - params - zoo_keys
        assert not unknown, f"{env_id}: {unknown} are neither {algo.__name__} arguments nor zoo keys"
        if "policy_kwargs" in hyperparams:
            # The zoo evaluates this string with torch as th and torch.nn as nn in scope.
            assert isinstance(eval(hyperparams["policy_kwargs"], {"th": th, "nn": th.nn}), dict)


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
