batch_size: 256
buffer_size: 1000000
demo_action_scaling: true
ent_coef: auto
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
gamma: 0.99
gradient_steps: 1
learning_rate: 0.0003
learning_starts: 0
n_timesteps: 500
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
tau: 0.005
train_freq: 1
