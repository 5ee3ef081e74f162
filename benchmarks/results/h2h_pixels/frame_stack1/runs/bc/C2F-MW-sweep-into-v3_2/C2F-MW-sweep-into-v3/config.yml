batch_size: 64
demo_action_scaling: true
env_kwargs:
  image_size: 64
  obs: pixels+state
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.7715792059898376
    - -0.0669451579451561
    - -0.7714101672172546
    - -0.8435761332511902
    - -0.7726776599884033
    - -0.6093355417251587
    - -0.2281356304883957
    - -1.0
    high:
    - 0.4597127437591553
    - 0.5104176998138428
    - 0.9583388566970825
    - 0.3393194377422333
    - 0.8053165674209595
    - 0.6085913777351379
    - 1.0
    - 1.0
learning_rate: 0.001
n_timesteps: 10000
offline_updates: 3000
policy: MultiInputPolicy
policy_kwargs: dict(net_arch=[256, 256], features_extractor_kwargs=dict(cnn_channels=(8,
  16, 32, 64)))
