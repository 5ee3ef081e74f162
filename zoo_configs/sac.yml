# rl-zoo3 hyperparameters for SAC (stable-baselines3) on the C2F tasks, as used by the head-to-head benchmark
# (python -m sb3_c2f.benchmark --algos sac ...; see docs/benchmark.md). The file is a plain zoo config:
#   python -m rl_zoo3.train --algo sac --env C2F/MW-drawer-open-v3 --gym-packages c2f_envs -conf zoo_configs/sac.yml
# trains it without demos. The benchmark runner gives it the scripted demos through
# sb3_c2f.DemoReplayBuffer (as replay_buffer_class, unmodified): batches of batch_size rows,
# round(batch_size * demo_fraction) of them demos (default 0.5, RLPD's 50/50 batches: 128 + 128 as for
# CQN), n_steps 1. Runner-only keys, if set here: demo_fraction,
# demo_buffer_size, n_steps, relabel_successes, demo_action_scaling (sb3_c2f.zoo reads the last one too;
# it is on for the Meta-World tasks, as for CQN/ARSQ, so that every algorithm acts in the same action space).
# learning_starts 0 as for CQN/ARSQ: the demos fill half of every batch from the first update.
# One entry per registered task (rl-zoo3 looks ids up by name), each merged from the default anchor.
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_starts: 0
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: "auto"
  policy_kwargs: "dict(net_arch=[256, 256])"

C2F/FineReach-v0:
  <<: *default
  n_timesteps: !!float 4e3

C2F/MW-drawer-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-drawer-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-unlock-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-window-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-window-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-button-press-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-coffee-button-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-handle-press-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-lever-pull-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-faucet-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-faucet-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-dial-turn-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-pick-place-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-pick-out-of-hole-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-bin-picking-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-push-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-plate-slide-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-coffee-pull-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-peg-insert-side-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-assembly-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-disassemble-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-shelf-place-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-sweep-into-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-sweep-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-hammer-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-basketball-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-reach-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-stick-push-v3:
  <<: *default
  demo_action_scaling: true

# robosuite tasks (Panda, joint-delta control, state observations).

C2F/RS-Lift-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-Stack-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-Door-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-PickPlaceCan-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-NutAssemblyRound-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-NutAssemblySquare-v0:
  <<: *default
  demo_action_scaling: true

# Pixel observations (the benchmark runner's --obs pixels / pixels+state; not a task id), merged over the task's
# entry, with SB3's MultiInputPolicy (a NatureCNN per camera: three convolutions, 32-64-64 channels, then 512
# features, the same size class as CQN's encoder). "pixels": sized for a 2-core CPU, as cqn.yml's (64x64 images,
# 64-row batches, half of them demos, a 100k-row replay memory); "pixels-gpu": 84x84 and 256-row batches.
pixels:
  batch_size: 64
  buffer_size: 100000
  env_kwargs:
    image_size: 64

pixels-gpu:
  batch_size: 256
  buffer_size: 100000
  env_kwargs:
    image_size: 84
