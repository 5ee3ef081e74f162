batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.40552815794944763
    - -0.13148215413093567
    - -0.49320173263549805
    - -0.6361099481582642
    - -0.4231998324394226
    - -0.5696161985397339
    - -0.5481840968132019
    - -1.0
    high:
    - 0.34323304891586304
    - 0.6181235313415527
    - 0.5984154343605042
    - 0.2524046003818512
    - 0.7936372756958008
    - 0.4218088686466217
    - 0.85996413230896
    - 1.0
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
