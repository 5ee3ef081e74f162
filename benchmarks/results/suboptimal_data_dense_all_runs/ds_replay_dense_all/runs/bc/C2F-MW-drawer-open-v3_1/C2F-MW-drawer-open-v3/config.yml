batch_size: 256
demo_action_scaling: true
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
learning_rate: 0.001
n_timesteps: 500
offline_updates: 3000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
