batch_size: 64
bc_lambda: 1.0
buffer_size: 100000
demo_action_scaling: true
env_kwargs:
  image_size: 64
  obs: pixels+state
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.4122620224952698
    - -0.37275028228759766
    - -1.0
    - -0.8573708534240723
    - -0.5172865390777588
    - -0.6181772351264954
    - -0.5424358248710632
    - -1.0
    high:
    - 0.7643941640853882
    - 0.5180573463439941
    - 0.7334392070770264
    - 0.6436759233474731
    - 0.7479546070098877
    - 0.6817089319229126
    - 1.0
    - 1.0
exploration_std: 0.01
gamma: 0.99
gradient_steps: 1
learning_rate: 0.0001
learning_starts: 0
n_timesteps: 10000
policy: MultiInputPolicy
policy_kwargs: dict(net_arch=[256, 256], num_atoms=101, v_min=-2.0, v_max=2.0, features_extractor_kwargs=dict(cnn_channels=(8,
  16, 32, 64)))
tau: 0.01
train_freq: 1
