# rl-zoo3-format hyperparameters of CBC (sb3_c2f.baselines.CBC): CQN trained with its BC loss alone (rl_coef 0;
# CQN paper, Table 1c), offline on the demos, the coarse-to-fine BC control of the head-to-head benchmark
# (python -m sb3_c2f.benchmark --algos cbc ...; issue 22). The runner runs its offline_updates before the
# first env step and evaluates it at step 0; the env steps of the run change nothing (a flat curve).
# Everything else is zoo_configs/cqn.yml's, entry by entry (same network, batches, action scaling).
default: &default
  policy: "MlpPolicy"
  offline_updates: 3000
  n_timesteps: !!float 2e4
  learning_starts: 0

C2F/FineReach-v0:
  <<: *default
  n_timesteps: !!float 4e3
  learning_rate: !!float 1e-4
  batch_size: 128
  demo_batch_size: 128
  policy_kwargs: "dict(net_arch=[256, 256])"

# Meta-World tasks (joint-delta control, state observations): the default settings with a 256x256 network and
# 128 + 128 batches, sized for CPU runs of the benchmark (docs/benchmark.md), and data-driven action scaling
# (CQN paper, appendix B): the runner and sb3_c2f.zoo wrap the env with
# DemoActionScaling.from_demos(env, demos, keep_dims=(-1,)) and give the demos in its units.
metaworld: &metaworld
  <<: *default
  batch_size: 128
  demo_batch_size: 128
  policy_kwargs: "dict(net_arch=[256, 256])"
  demo_action_scaling: true

C2F/MW-drawer-open-v3:
  <<: *metaworld
  n_timesteps: !!float 3e4

C2F/MW-button-press-v3:
  <<: *metaworld
  n_timesteps: !!float 3e4

C2F/MW-drawer-close-v3:
  <<: *metaworld

C2F/MW-door-open-v3:
  <<: *metaworld

C2F/MW-door-close-v3:
  <<: *metaworld

C2F/MW-door-unlock-v3:
  <<: *metaworld

C2F/MW-window-open-v3:
  <<: *metaworld

C2F/MW-window-close-v3:
  <<: *metaworld

C2F/MW-coffee-button-v3:
  <<: *metaworld

C2F/MW-handle-press-v3:
  <<: *metaworld

C2F/MW-lever-pull-v3:
  <<: *metaworld

C2F/MW-faucet-open-v3:
  <<: *metaworld

C2F/MW-faucet-close-v3:
  <<: *metaworld

C2F/MW-dial-turn-v3:
  <<: *metaworld

C2F/MW-pick-place-v3:
  <<: *metaworld

C2F/MW-pick-out-of-hole-v3:
  <<: *metaworld

C2F/MW-bin-picking-v3:
  <<: *metaworld

C2F/MW-push-v3:
  <<: *metaworld

C2F/MW-plate-slide-v3:
  <<: *metaworld

C2F/MW-coffee-pull-v3:
  <<: *metaworld

C2F/MW-peg-insert-side-v3:
  <<: *metaworld

C2F/MW-assembly-v3:
  <<: *metaworld

C2F/MW-disassemble-v3:
  <<: *metaworld

C2F/MW-shelf-place-v3:
  <<: *metaworld

C2F/MW-sweep-into-v3:
  <<: *metaworld

C2F/MW-sweep-v3:
  <<: *metaworld

C2F/MW-hammer-v3:
  <<: *metaworld

C2F/MW-basketball-v3:
  <<: *metaworld

C2F/MW-reach-v3:
  <<: *metaworld

C2F/MW-stick-push-v3:
  <<: *metaworld

# robosuite tasks (Panda, joint-delta control, state observations): the Meta-World settings.

C2F/RS-Lift-v0:
  <<: *metaworld

C2F/RS-Stack-v0:
  <<: *metaworld

C2F/RS-Door-v0:
  <<: *metaworld

C2F/RS-PickPlaceCan-v0:
  <<: *metaworld

C2F/RS-NutAssemblyRound-v0:
  <<: *metaworld

C2F/RS-NutAssemblySquare-v0:
  <<: *metaworld
