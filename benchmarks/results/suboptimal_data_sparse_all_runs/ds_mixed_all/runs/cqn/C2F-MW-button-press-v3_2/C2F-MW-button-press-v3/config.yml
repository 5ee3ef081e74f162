batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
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
learning_starts: 0
n_timesteps: 500
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
