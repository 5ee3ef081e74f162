# ARSQ on Meta-World with dense rewards (gym.make(id, reward="dense"): Meta-World's shaped reward, 0-10 per
# step, no termination), for issue 24's dense-reward rerun of the suboptimal-data grid
# (python benchmarks/suboptimal_data.py --reward dense --bc-data all --conf-dir zoo_configs/metaworld_dense).
# The loss settings are the ARSQ paper's dense-reward (D4RL) column as the authors' ARSQ-main release sets it for
# the mixture datasets (d4rl/arsq_d4rl/cfgs/sqar.yaml with the HalfCheetah medium-replay and medium-expert
# env_cfg, zoo_configs/d4rl/halfcheetah-medium-replay/arsq.yml): 1 level x 41 bins, temperature 0.01, Bellman
# term at 1.0, margin BC at 0.1 with C_m = -1, acting with the online networks, Adam at 3e-4 without weight
# decay, tau 0.005, 1-step returns. There is no Meta-World value in the paper: the BC weight varies per D4RL
# dataset (0.03 to 10), and this one is the mixtures' (their medium datasets' is bc-v at 1.0, not used here).
# Kept from the sparse grid's entries (zoo_configs/arsq.yml), for the CPU budget: the 256x256 network with its
# layer norm and trunk, 128 + 128 batches, data-driven action scaling.
metaworld_dense: &metaworld_dense
  policy: "MlpPolicy"
  n_timesteps: !!float 3e4
  learning_starts: 0
  batch_size: 128
  demo_batch_size: 128
  policy_kwargs: "dict(net_arch=[256, 256])"
  demo_action_scaling: true
  levels: 1
  bins: 41
  alpha: 0.01
  learning_rate: !!float 3e-4
  weight_decay: 0.0
  tau: 0.005
  n_steps: 1
  rl_coef: 1.0
  bc_coef: 0.1
  bc_loss: "margin"
  bc_margin: -1.0
  act_with: "online"

C2F/MW-drawer-open-v3:
  <<: *metaworld_dense

C2F/MW-button-press-v3:
  <<: *metaworld_dense

C2F/MW-door-open-v3:
  <<: *metaworld_dense

C2F/MW-pick-place-v3:
  <<: *metaworld_dense
