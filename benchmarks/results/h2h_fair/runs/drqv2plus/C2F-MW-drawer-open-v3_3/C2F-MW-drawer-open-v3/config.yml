batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
demo_action_scaling: true
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.22249238193035126
    - -0.44723525643348694
    - -0.6178361177444458
    - -0.45488670468330383
    - -0.2258855104446411
    - -0.4456457495689392
    - -0.4207833707332611
    - -1.0
    high:
    - 0.2615450918674469
    - 0.40822386741638184
    - 0.4881432056427002
    - 0.7676061391830444
    - 0.7179663181304932
    - 0.4001190662384033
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
