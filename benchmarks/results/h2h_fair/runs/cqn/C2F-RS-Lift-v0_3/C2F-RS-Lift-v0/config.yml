batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.4344336688518524
    - -1.0
    - -0.4318571090698242
    - -0.6496686339378357
    - -0.6604843735694885
    - -1.0
    - -1.0
    - -1.0
    high:
    - 0.3554484248161316
    - 1.0
    - 0.3937113881111145
    - 1.0
    - 0.6695348620414734
    - 0.5652989149093628
    - 1.0
    - 1.0
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
