# rl-zoo3 hyperparameters for CQN (sb3_c2f). Run with:
#   python -m sb3_c2f.zoo train --algo cqn --env C2F/FineReach-v0 --demos 20
# Defaults not listed here are the paper's (Seo et al. 2024, Table 4).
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
  learning_rate: !!float 3e-4
  weight_decay: 0.0
  v_min: -300.0
  v_max: 0.0
  rl_coef: 1.0
  bc_loss: "none"
  demo_batch_size: 0
  act_with: "online"
  exploration_std: 0.1
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"

# Meta-World tasks of c2f_envs (joint-delta control, state observations).
C2F/MW-drawer-open-v3:
  <<: *default
  n_timesteps: !!float 3e4
  policy_kwargs: "dict(net_arch=[512, 512])"

C2F/MW-button-press-v3:
  <<: *default
  n_timesteps: !!float 3e4
  policy_kwargs: "dict(net_arch=[512, 512])"
