# rl-zoo3 hyperparameters for ARSQ (sb3_c2f). Run with:
#   python -m sb3_c2f.zoo train --algo arsq --env C2F/FineReach-v0 --demos 50
# Defaults not listed here are the paper's RLBench column (Liu et al. 2025, Table 2);
# the Pendulum entry follows its D4RL column (ARSQ.DENSE_STATE_PRESET).
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_starts: 0

C2F/FineReach-v0:
  <<: *default
  n_timesteps: !!float 4e3
  learning_rate: !!float 1e-4
  batch_size: 128
  demo_batch_size: 128
  policy_kwargs: "dict(net_arch=[256, 256])"

Pendulum-v1:
  <<: *default
  n_timesteps: !!float 2e4
  learning_starts: 1000
  alpha: 0.01
  levels: 2
  bins: 7
  learning_rate: !!float 3e-4
  weight_decay: 0.0
  tau: 0.005
  batch_size: 512
  demo_batch_size: 0
  rl_coef: 1.0
  bc_loss: "none"
  act_with: "online"
  policy_kwargs: "dict(net_arch=[512, 512, 512], activation_fn=nn.Tanh, layer_norm=False, optimizer_class=th.optim.Adam)"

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

# Pixel observations (the benchmark runner's --obs pixels / pixels+state; not a task id), merged over the task's
# entry with the MultiInputPolicy, sized as cqn.yml's: "pixels" for a 2-core CPU (64x64 images, 32 + 32 rows,
# the authors' encoder with a quarter of its channels), "pixels-gpu" the paper's RLBench sizes (84x84, 256 + 256).
pixels:
  batch_size: 32
  demo_batch_size: 32
  buffer_size: 100000
  env_kwargs:
    image_size: 64
  policy_kwargs: "dict(net_arch=[256, 256], features_extractor_kwargs=dict(cnn_channels=(8, 16, 32, 64)))"

pixels-gpu:
  batch_size: 256
  demo_batch_size: 256
  buffer_size: 100000
  env_kwargs:
    image_size: 84
