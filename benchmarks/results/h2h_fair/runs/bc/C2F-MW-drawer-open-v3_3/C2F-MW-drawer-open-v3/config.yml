batch_size: 256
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
learning_rate: 0.001
n_timesteps: 10000
offline_updates: 3000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
