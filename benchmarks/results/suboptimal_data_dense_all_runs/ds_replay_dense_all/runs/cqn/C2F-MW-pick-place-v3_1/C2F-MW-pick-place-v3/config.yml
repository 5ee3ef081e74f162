batch_size: 128
bc_coef: 1.0
bc_loss: margin+fosd
bc_margin: 1.0
bins: 41
demo_action_scaling: true
demo_batch_size: 128
env_kwargs:
  reward: dense
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    high:
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
exploration_std: 0.1
learning_rate: 0.0001
learning_starts: 0
levels: 1
n_steps: 1
n_timesteps: 500
num_atoms: 51
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
rl_coef: 1.0
tau: 0.005
v_max: 1000.0
v_min: 0.0
weight_decay: 0.0
