# rl-zoo3-format hyperparameters of RLPD (sb3_c2f.baselines.RLPD; Ball et al. 2023): SAC with LayerNorm critics,
# an ensemble of 10 with the TD target's minimum over 2 drawn at random, the actor on the ensemble mean, target
# entropy -|A|/2, and symmetric 50/50 sampling of prior data (the benchmark runner's demo buffer: 128 demo + 128
# online rows). Update-to-data ratio: RLPD uses 20; this CPU gets 2 (gradient_steps: 2), which makes an env step
# cost about what a CQN step costs (11 networks of 256 x 256 per update, about 3.7x SAC's 3, twice per step, against
# CQN's 7x SAC), so that the head-to-head compares methods at one compute budget. No BC term (RLPD has none).
# Everything else is zoo_configs/sac.yml's, entry by entry (demo action scaling on Meta-World and robosuite).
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
  gradient_steps: 2
  ent_coef: "auto"
  num_min_qs: 2
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=10)"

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
