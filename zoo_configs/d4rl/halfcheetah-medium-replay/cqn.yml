# CQN as the ARSQ paper's D4RL baseline for halfcheetah-medium-replay: the authors' ARSQ-main release,
# d4rl/arsq_d4rl/cfgs/cqn.yaml with env_cfg/cmr.yaml (its levels and bins, critic_lambda -> rl_coef,
# bc_lambda -> bc_coef), 1-step returns, the C51 support [0, 4000], exploration std 0.1, Adam (AdamW without
# weight decay) at 1e-4, tau 0.005, margin m = 1.0. Every episode of the dataset is BC data (bc_data "all";
# pass demonstrations="minari:<id>"); batch 512 at mixing ratio 0.5 -> 256 + 256; learning_starts 1000 stands
# for their one online trajectory before the first update; n_timesteps is the paper's 500k env steps.
HalfCheetah-v5:
  policy: "MlpPolicy"
  n_timesteps: !!float 5e5
  learning_starts: 1000
  gamma: 0.99
  levels: 1
  bins: 41
  learning_rate: !!float 1e-4
  weight_decay: 0.0
  tau: 0.005
  batch_size: 256
  demo_batch_size: 256
  n_steps: 1
  num_atoms: 51
  v_min: 0.0
  v_max: 4000.0
  exploration_std: 0.1
  rl_coef: 1.0
  bc_coef: 1.0
  bc_loss: "margin+fosd"
  bc_margin: 1.0
  bc_data: "all"
  policy_kwargs: "dict(net_arch=[512, 512])"
