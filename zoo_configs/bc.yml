# rl-zoo3-format hyperparameters of plain behaviour cloning (sb3_c2f.baselines.BC), the BC-alone control of the
# head-to-head benchmark (python -m sb3_c2f.benchmark --algos bc ...; issue 22). BC is trained offline on the
# scripted demos only: the runner runs its offline_updates (Adam steps of MSE on the demo actions) before the
# first env step and evaluates it at step 0; the env steps of the run change nothing (a flat curve).
# 256 x 256: the width of CQN's critic in zoo_configs/cqn.yml. demo_action_scaling as for every algorithm (the same
# action space).
# One entry per registered task (rl-zoo3 looks ids up by name), each merged from the default anchor.
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_rate: !!float 1e-3
  batch_size: 256
  offline_updates: 3000
  policy_kwargs: "dict(net_arch=[256, 256])"

C2F/FineReach-v0:
  <<: *default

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
# entry, with the MultiInputPolicy: CQN's camera encoder per image (BC's default for the pixel policies) and random
# shifts of 4 pixels on the demo images, as the pixel RL methods have. "pixels": sized for a 2-core CPU as cqn.yml's
# (64x64 images, 64 demo rows per update, a quarter of the encoder's channels); "pixels-gpu": 84x84, 256 rows and
# the authors' channels.
pixels:
  batch_size: 64
  env_kwargs:
    image_size: 64
  policy_kwargs: "dict(net_arch=[256, 256], features_extractor_kwargs=dict(cnn_channels=(8, 16, 32, 64)))"

pixels-gpu:
  batch_size: 256
  env_kwargs:
    image_size: 84
  policy_kwargs: "dict(net_arch=[256, 256])"
