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

C2F/MW-drawer-open-v3:
  <<: *default
  n_timesteps: !!float 3e4

C2F/MW-button-press-v3:
  <<: *default
  n_timesteps: !!float 3e4
