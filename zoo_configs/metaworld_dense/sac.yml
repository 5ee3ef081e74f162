# SAC on Meta-World with dense rewards, for issue 24's dense-reward rerun of the suboptimal-data grid
# (python benchmarks/suboptimal_data.py --reward dense --bc-data all --conf-dir zoo_configs/metaworld_dense):
# the packaged entries (zoo_configs/sac.yml) unchanged. SAC has no setting tied to the reward's scale (its
# entropy coefficient is tuned), and the demos reach it through the runner's DemoReplayBuffer as in the sparse grid.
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
  demo_action_scaling: true

C2F/MW-drawer-open-v3:
  <<: *default

C2F/MW-button-press-v3:
  <<: *default

C2F/MW-door-open-v3:
  <<: *default

C2F/MW-pick-place-v3:
  <<: *default
