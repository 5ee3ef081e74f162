batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
demo_action_scaling: true
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.6542995572090149
    - -0.030486823990941048
    - -0.5719385743141174
    - -0.6169527769088745
    - -0.788247287273407
    - -0.5742320418357849
    - -0.2875013053417206
    - -1.0
    high:
    - 0.3908839225769043
    - 0.5252499580383301
    - 0.5989243984222412
    - 0.16529488563537598
    - 0.7877455353736877
    - 0.27124863862991333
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
