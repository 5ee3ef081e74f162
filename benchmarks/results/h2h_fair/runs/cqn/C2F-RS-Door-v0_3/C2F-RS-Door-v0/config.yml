batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.4351644515991211
    - -0.11420341581106186
    - -1.0
    - -1.0
    - -1.0
    - -1.0
    - -0.013211682438850403
    - -1.0
    high:
    - 1.0
    - 1.0
    - 0.2687508761882782
    - 1.0
    - 0.9534724950790405
    - 1.0
    - 1.0
    - 1.0
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
