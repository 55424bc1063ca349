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
# - a lift curriculum and a wider worker (session 26): a quarter of the training episodes start with the box
#   held between the closed pads, 1-8 cm up (env.held_start, env.held_height; evaluation always starts at
#   home), and 10x the worker's entropy bonus (algo.ent_coef=0.01). Without them about one run in three
#   gripped in every episode and never lifted: its claw had never been in the air with the box, and
#   opened there (sessions 20-25). With both, 7 of 8 runs passed 90 % (benchmarks/RESULTS.md, sessions 26, 27;
#   seed 1 in plain CPU float32 still grips and never lifts, as flat PPO's seed 1 does).
# - a floor under the worker's log std (algo.log_std_min=-1.2, std 0.30, sessions 28, 29): seed 1's
#   claw noise had collapsed (log std -3.4) while it gripped, so it never tried to hold in the air; with
#   the floor CPU float32 seeds 0-5 lifted in 95.8 / 96.0 / 99.1 / 99.1 / 99.9 / 99.2 % of 1,024 episodes (sessions 28-33).
mode: hierarchical
tau: 10
envs: 256                  # 256 x 8 minibatches (session 20, before held starts and ent_coef): on an H100 100 / 95.4 / 0 % (seeds 0-2) in 143 s for all three with compile; 1,024 x 4 for 12M steps gave 99.1 / 52.9 / 0 % (sessions 9, 11); 4,096 x 16 never lifted in 50M
total_steps: 3500000       # on the CPU (2 cores) about 22 minutes: 86.0 / 98.1 / 98.7 % (session 15)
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
  held_start: 0.25         # share of training episodes that start with the box held (a reverse curriculum for the lift)
  held_height: 0.08        # ... lifted uniformly 1 cm to 8 cm above its rest
algo:
  windows_per_iter: 2
  gamma: 0.97
  epochs: 4
  num_minibatches: 8        # 640 samples each (256 envs x 10 steps x 2 windows / 8)
  max_grad_norm: 1.0
  obs_clip: 10.0
  obs_std_min: 0.01
  worker_mean: tanh
  lr_schedule: linear
  ent_coef: 0.01            # 10x the default: the worker's claw noise stays wide enough to try holding in the air
  log_std_min: -1.2         # floor under the worker's log std (std 0.30): in CPU float32 seed 1 had collapsed to std 0.03 gripping and never lifted; with it seeds 0-3 lift (sessions 28, 29); null: the session-26 preset
