# ARSQ with the paper's D4RL settings for hopper-medium-replay (Liu et al. 2025): the authors' ARSQ-main release,
# d4rl/arsq_d4rl/cfgs/sqar.yaml with env_cfg/hmr.yaml. Online RL from the dataset (D4RL-style, made locally:
# c2f_envs.make_dataset("Hopper-v5", "medium-replay")) with every episode as BC data: pass
# demonstrations="minari:<id>" and bc_data="all" (the authors' demo_ratio 100). Mapping: cql_min_q_weight ->
# bc_coef, cql_type "cql" -> bc_loss "bc-v" (logsumexp at temperature 1) and "margin" -> "margin",
# cql_clip_diff_min -> bc_margin (C_m), bellman_loss_coef -> rl_coef; batch 512 at mixing ratio 0.5 -> 256 + 256;
# learning_starts 1000 stands for their one online trajectory before the first update. n_timesteps is the
# paper's budget (500k env steps); CPU runs take less (-n).
Hopper-v5:
  policy: "MlpPolicy"
  n_timesteps: !!float 5e5
  learning_starts: 1000
  gamma: 0.99
  levels: 2
  bins: 7
  alpha: 0.01
  learning_rate: !!float 3e-4
  weight_decay: 0.0
  tau: 0.005
  batch_size: 256
  demo_batch_size: 256
  n_steps: 1
  rl_coef: 1.0
  bc_coef: 0.03
  bc_loss: "margin"
  bc_margin: 1.0
  act_with: "online"
  bc_data: "all"
  policy_kwargs: "dict(net_arch=[512, 512, 512], activation_fn=nn.Tanh, layer_norm=False, trunk_dim=None, optimizer_class=th.optim.Adam)"
