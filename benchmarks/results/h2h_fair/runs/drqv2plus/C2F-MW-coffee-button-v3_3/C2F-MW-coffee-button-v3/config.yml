batch_size: 256
bc_lambda: 1.0
buffer_size: 1000000
demo_action_scaling: true
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.41480520367622375
    - -0.012745813466608524
    - -0.436657577753067
    - -0.6567463278770447
    - -0.30260950326919556
    - -0.037417951971292496
    - -0.32802045345306396
    - -1.0
    high:
    - 0.5076677799224854
    - 0.5921891331672668
    - 0.33745795488357544
    - 2.9202240625636477e-09
    - 0.31724098324775696
    - 0.3725414276123047
    - 0.6782631874084473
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
