# Plain BC (sb3_c2f.baselines.BC) on Meta-World with dense rewards, for issue 24's dense-reward rerun of the
# suboptimal-data grid (python benchmarks/suboptimal_data.py --reward dense --bc-data all --conf-dir
# zoo_configs/metaworld_dense): the packaged entries (zoo_configs/bc.yml) unchanged; BC reads no reward. The
# grid's --pretrain sets its offline updates, as for every algorithm.
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_rate: !!float 1e-3
  batch_size: 256
  offline_updates: 3000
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
