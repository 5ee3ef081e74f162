batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
demo_action_scaling: true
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
