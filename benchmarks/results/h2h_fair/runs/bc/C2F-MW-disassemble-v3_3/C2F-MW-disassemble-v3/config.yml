batch_size: 256
demo_action_scaling: true
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.8386141061782837
    - -0.404468834400177
    - -0.5188648700714111
    - -0.691029965877533
    - -0.5789930820465088
    - -0.47754061222076416
    - -0.2302817702293396
    - -1.0
    high:
    - 0.18847514688968658
    - 0.6365988254547119
    - 0.5945301055908203
    - 0.12941637635231018
    - 0.79990553855896
    - 0.642456591129303
    - 0.7793346643447876
    - 1.0
learning_rate: 0.001
n_timesteps: 10000
offline_updates: 3000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
