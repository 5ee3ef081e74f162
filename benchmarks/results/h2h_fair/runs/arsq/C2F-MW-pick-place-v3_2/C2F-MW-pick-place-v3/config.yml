batch_size: 128
demo_action_scaling: true
demo_batch_size: 128
env_wrapper:
- sb3_c2f.common.wrappers.DemoActionScaling:
    low:
    - -0.5377342104911804
    - -0.03908827155828476
    - -0.28300002217292786
    - -0.7817273139953613
    - -0.7155210375785828
    - -0.5363247990608215
    - -0.29000720381736755
    - -1.0
    high:
    - 0.3654021620750427
    - 0.6231005191802979
    - 0.6952356696128845
    - 0.2861621379852295
    - 0.8172076344490051
    - 0.5898773670196533
    - 1.0
    - 1.0
learning_starts: 0
n_timesteps: 10000
policy: MlpPolicy
policy_kwargs: dict(net_arch=[256, 256])
