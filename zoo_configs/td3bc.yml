# rl-zoo3-format hyperparameters of TD3+BC (sb3_c2f.baselines.TD3BC; Fujimoto and Gu 2021): TD3 whose actor loss
# adds the MSE to the demo actions on the demo rows of each batch, with the Q term scaled by alpha / mean|Q|
# (alpha 2.5). The paper's values (sfujim/TD3_BC): lr 3e-4 for actor and critic, batch 256, tau 0.005, target
# policy noise 0.2 clipped at 0.5, an actor step every 2 critic steps (SB3's TD3 defaults for the last three).
# Online additions: exploration noise N(0, 0.1) as zoo_configs/td3.yml; no state normalisation (the paper
# normalises by the offline dataset's statistics, which 10 demos and a growing buffer do not have). The benchmark
# runner gives it the scripted demos through sb3_c2f.DemoReplayBuffer (50/50 batches; the demo rows carry
# is_demo, which the BC term reads), demo action scaling on the Meta-World and robosuite tasks.
default: &default
  policy: "MlpPolicy"
  n_timesteps: !!float 2e4
  learning_starts: 0
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: "normal"
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"
  alpha: 2.5

C2F/FineReach-v0:
  <<: *default
  n_timesteps: !!float 4e3

C2F/MW-drawer-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-drawer-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-door-unlock-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-window-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-window-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-button-press-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-coffee-button-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-handle-press-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-lever-pull-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-faucet-open-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-faucet-close-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-dial-turn-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-pick-place-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-pick-out-of-hole-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-bin-picking-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-push-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-plate-slide-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-coffee-pull-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-peg-insert-side-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-assembly-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-disassemble-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-shelf-place-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-sweep-into-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-sweep-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-hammer-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-basketball-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-reach-v3:
  <<: *default
  demo_action_scaling: true

C2F/MW-stick-push-v3:
  <<: *default
  demo_action_scaling: true

# robosuite tasks (Panda, joint-delta control, state observations).

C2F/RS-Lift-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-Stack-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-Door-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-PickPlaceCan-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-NutAssemblyRound-v0:
  <<: *default
  demo_action_scaling: true

C2F/RS-NutAssemblySquare-v0:
  <<: *default
  demo_action_scaling: true
