# CQN on Meta-World with dense rewards (gym.make(id, reward="dense"): Meta-World's shaped reward, 0-10 per
# step, no termination), for issue 24's dense-reward rerun of the suboptimal-data grid
# (python benchmarks/suboptimal_data.py --reward dense --bc-data all --conf-dir zoo_configs/metaworld_dense).
# The packaged entries' C51 support of [-2, 2] is sized for sparse returns (at most 1) and clips these
# (a 140-step episode at the top reward returns up to 755 discounted, bootstrapped values up to 10 / 0.01 = 1,000):
# CQN refuses it (sb3_c2f.common.distributional.check_support). The support here is [0, 1000], the bound of the
# returns, with the authors' 51 atoms. The other settings are the ARSQ paper's CQN baseline on its dense-reward
# (D4RL) tasks, as in the authors' ARSQ-main release (d4rl/arsq_d4rl/cfgs/cqn.yaml with the HalfCheetah env_cfg,
# zoo_configs/d4rl/halfcheetah-medium-replay/cqn.yml): 1 level x 41 bins, 1-step returns, Bellman term and
# margin+FOSD BC at 1.0 with margin 1.0, exploration std 0.1, Adam at 1e-4 without weight decay, tau 0.005.
# Kept from the sparse grid's entries (zoo_configs/cqn.yml), for the CPU budget: the 256x256 network,
# 128 + 128 batches, data-driven action scaling.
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
  learning_rate: !!float 1e-4
  weight_decay: 0.0
  tau: 0.005
  n_steps: 1
  num_atoms: 51
  v_min: 0.0
  v_max: 1000.0
  exploration_std: 0.1
  rl_coef: 1.0
  bc_coef: 1.0
  bc_loss: "margin+fosd"
  bc_margin: 1.0

C2F/MW-drawer-open-v3:
  <<: *metaworld_dense

C2F/MW-button-press-v3:
  <<: *metaworld_dense

C2F/MW-door-open-v3:
  <<: *metaworld_dense

C2F/MW-pick-place-v3:
  <<: *metaworld_dense
