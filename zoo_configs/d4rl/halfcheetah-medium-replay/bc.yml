# Plain behaviour cloning (sb3_c2f.baselines.BC) on halfcheetah-medium-replay: the BC-alone row of the ARSQ paper-protocol grid
# (issue 24). Every episode of the dataset is BC data (bc_data "all", as ARSQ and CQN get it here); trained
# offline before the first env step (offline_updates Adam steps of MSE on the actions, batch 256), then flat.
# The width and depth of ARSQ's network in this folder (3 x 512; CQN's is 2 x 512). 20,000 updates is a CPU
# budget, chosen here, not the paper's: say so where its numbers are quoted.
HalfCheetah-v5:
  policy: "MlpPolicy"
  n_timesteps: !!float 5e5
  learning_rate: !!float 3e-4
  batch_size: 256
  offline_updates: 20000
  bc_data: "all"
  policy_kwargs: "dict(net_arch=[512, 512, 512])"
