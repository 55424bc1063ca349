# @package _global_
# Make it grasp (issue 6): the hierarchical trainer with what the paper lacked, each a config key.
#   python -m hrl_mjx.train experiment=solve run_dir=runs/solve && python -m hrl_mjx.evaluate run_dir=runs/solve episodes=1024
# - action_mode=cartesian: the worker moves the hand target (IK keeps the claw pointing down) instead
#   of setting absolute joint angles; one action step moves the hand at most hand_step metres.
# - r_gripper (eq. 16) also pays for holding (grip_grasp) and lifting (grip_lift) the object, and
#   pays for closing the claw only near the object (grip_close_radius).
# - d(H, C) enters both sub-task rewards as tanh(10 d) - 1 (reach_shape=tanh): steep near the object.
# - every reward pays 0.02 |xyz move|^2 (move_cost): the target is clipped at the table, so without it
#   a gripping worker kept pressing down at no cost and never learned the upward move (benchmarks/RESULTS.md).
# - shorter episodes (200 steps, 4 s: the scripted grasp needs 3.3 s), tau = 10, gamma 0.97.
# - a stable worker: gradients clipped to norm 1, normalised observations clipped to +-10 and their
#   std floored at 1 cm (radians for joints), and the Gaussian's mean kept in the action box by a tanh.
#   Without them the worker's PPO updates blew up (approx KL in the hundreds, its mean actions in the
#   hundreds where the env clips at 1) as soon as it gripped or lifted, and it collapsed (benchmarks/RESULTS.md).
# - both learning rates fall linearly to 0 at total_steps (algo.lr_schedule=linear): at a constant rate
#   the last updates undid a policy that had lifted in 97 % of episodes (14.5 % at the end); with the
#   schedule three CPU seeds ended at 100, 98.5 and 95.1 % (benchmarks/RESULTS.md). Set total_steps to the
#   budget you will train for: a run stopped early keeps a rate that has not fallen yet.
mode: hierarchical
tau: 10
envs: 1024                 # on an H100, 4,096 envs x 16 minibatches (the same updates per env step, on 4x longer rollouts) gripped but never lifted in 50M steps; 1,024 x 4 lifted from 2.9M
total_steps: 12000000      # about 2.6 minutes on an H100 with compile, estimated from 102,000 steps/s and a 40 s compile (not yet run to its end there)
lr: 1.0e-3
manager_lr: 1.0e-3
manager_reward: task
alpha_bias: 0.0
checkpoint_every: 50       # 4,096 envs' checkpoint took 1.2 s on an H100, so every 10 iterations cost 30 % of that run (at CPU sizes pass checkpoint_every=10: `best` is only kept at checkpoints)
env:
  episode_length: 200
  action_mode: cartesian
  hand_step: 0.01
  grip_grasp: 1.0
  grip_lift: 4.0
  grip_close_radius: 0.03
  reach_shape: tanh
  move_cost: 0.02          # every reward pays 0.02 |xyz move|^2: pressing into the table is no longer free
algo:
  windows_per_iter: 2
  gamma: 0.97
  epochs: 4
  num_minibatches: 4        # 5,120 samples each
  max_grad_norm: 1.0
  obs_clip: 10.0
  obs_std_min: 0.01
  worker_mean: tanh
  lr_schedule: linear
