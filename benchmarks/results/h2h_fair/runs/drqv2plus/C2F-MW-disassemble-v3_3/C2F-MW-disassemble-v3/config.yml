batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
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
exploration_std: 0.01
gamma: 0.99
gradient_steps: 1
learning_rate: 0.0001
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256], num_atoms=101, v_min=-2.0, v_max=2.0)
tau: 0.01
train_freq: 1
