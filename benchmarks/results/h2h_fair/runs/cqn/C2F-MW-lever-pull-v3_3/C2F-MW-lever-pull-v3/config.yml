batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.899782657623291
    - -0.331482470035553
    - -0.6773415803909302
    - -1.0
    - -0.8784206509590149
    - -0.7675467729568481
    - -0.4529809057712555
    - -1.0
    high:
    - 0.5825492143630981
    - 1.0
    - 0.6767287254333496
    - 0.5460359454154968
    - 0.8512310981750488
    - 1.0
    - 0.7719514966011047
    - 1.0
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
