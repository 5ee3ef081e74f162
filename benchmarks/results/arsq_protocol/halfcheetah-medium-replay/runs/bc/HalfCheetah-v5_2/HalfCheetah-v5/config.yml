batch_size: 256
bc_data: all
learning_rate: 0.0003
n_timesteps: 10000
offline_updates: 20000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[512, 512, 512])
