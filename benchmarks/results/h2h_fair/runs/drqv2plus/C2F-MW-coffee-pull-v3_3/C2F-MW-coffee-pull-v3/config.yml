batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
demo_action_scaling: true
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.38688698410987854
    - -0.35213491320610046
    - -0.19048911333084106
    - -0.6816408038139343
    - -0.5279030203819275
    - -0.4569953382015228
    - -0.49615907669067383
    - -1.0
    high:
    - 0.43640974164009094
    - 0.6008623242378235
    - 0.7008774280548096
    - 0.781413197517395
    - 0.3589920699596405
    - 0.22894498705863953
    - 0.5921251177787781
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
