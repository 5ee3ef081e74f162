# rl-zoo3-format hyperparameters of DrQ-v2+ (sb3_c2f.baselines.DrQV2Plus), the CQN paper's strong baseline in its
# state-based form: deterministic actor with a BC term on the demo rows (bc_lambda 1), twin C51 critics on [-2, 2]
# (101 atoms), exploration std 0.01, AdamW lr 1e-4 with weight decay 0.1, tau 0.01, 1-step returns (the authors'
# cfgs/config_rlbench_drqv2plus.yaml). One change for this CPU: 256 x 256 MLPs (theirs: 1024), the width every
# algorithm of the benchmark's configs has. The benchmark runner gives it the scripted demos through
# sb3_c2f.DemoReplayBuffer (50/50 batches of 128 + 128 rows, relabelling of successful
# episodes, demo rows flagged for the BC term) and demo action scaling on the Meta-World and robosuite tasks.
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_starts: 0
  learning_rate: !!float 1e-4
  buffer_size: 1000000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  bc_lambda: 1.0
  exploration_std: 0.01
  policy_kwargs: "dict(net_arch=[256, 256], num_atoms=101, v_min=-2.0, v_max=2.0)"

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
# entry, with the MultiInputPolicy (DrQV2PlusPixelPolicy: CQN's camera encoder per image, trained by the critic's
# loss, random shifts of 4 pixels, the actor on the features detached, as the authors' drqv2plus.py). "pixels" is
# sized for a 2-core CPU as cqn.yml's: 64x64 images, 64-row batches of which half are demos (32 + 32, CQN's), the
# encoder with a quarter of the authors' channels (8-64), a 100k-row replay memory. "pixels-gpu": the paper's
# sizes (84x84, 256 + 256 rows, channels 32-256, 1,024-wide MLPs as in the authors' config), with --device cuda.
pixels:
  batch_size: 64
  buffer_size: 100000
  env_kwargs:
    image_size: 64
  policy_kwargs: "dict(net_arch=[256, 256], num_atoms=101, v_min=-2.0, v_max=2.0, features_extractor_kwargs=dict(cnn_channels=(8, 16, 32, 64)))"

pixels-gpu:
  batch_size: 512
  buffer_size: 100000
  env_kwargs:
    image_size: 84
  policy_kwargs: "dict(net_arch=[1024, 1024], num_atoms=101, v_min=-2.0, v_max=2.0)"
