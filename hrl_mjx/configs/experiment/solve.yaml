# @package _global_
# Make it grasp and lift: the paper's hierarchy (a Beta manager every tau steps, one worker on eq. 17) with
# what stands in the way of a lift changed, each a config key (docs/fidelity.md says why each, docs/results.md
# what the preset gives).
#   python -m hrl_mjx.train experiment=solve run_dir=runs/solve && python -m hrl_mjx.evaluate run_dir=runs/solve episodes=1024
mode: hierarchical
tau: 10                    # a manager decision every 10 steps: 20 windows in the 200-step episode
envs: 256                  # a small batch (x 8 minibatches): at the same updates per env step, 4,096 envs grip and never lift
total_steps: 3500000       # the budget over which the learning rates fall to 0 (about 25 minutes a run on 2 CPU cores)
lr: 1.0e-3
manager_lr: 1.0e-3
manager_reward: task       # the manager is paid the env's task reward, which pays reaching, holding and lifting
alpha_bias: 0.0            # no bias: the manager's alpha is used as it picks it
checkpoint_every: 50       # a checkpoint costs about a second on a GPU; at CPU sizes pass checkpoint_every=10 (`best` is kept only at checkpoints)
env:
  episode_length: 200      # 4 s: the scripted grasp needs 3.3 s
  action_mode: cartesian   # the worker moves the hand target and IK keeps the claw pointing down, instead of setting joint angles
  hand_step: 0.01          # at most 1 cm of hand travel per action step
  grip_grasp: 1.0          # r_gripper also pays for holding the object ...
  grip_lift: 4.0           # ... and for lifting it, where eq. 16 pays only for closing the claw
  grip_close_radius: 0.03  # the claw term pays for closing only within 3 cm of the object
  reach_shape: tanh        # d(H, C) enters both sub-task rewards as tanh(10 d) - 1: steep near the object
  move_cost: 0.02          # every reward pays 0.02 |xyz move|^2: the target is clipped at the table, and pressing into it must not be free
  held_start: 0.25         # a quarter of the training episodes start with the box held (a reverse curriculum for the lift; evaluation starts at home)
  held_height: 0.08        # ... lifted uniformly 1 cm to 8 cm above its rest
algo:
  windows_per_iter: 2
  gamma: 0.97              # a horizon of about 33 steps (1 / (1 - gamma)) for the short episodes
  epochs: 4
  num_minibatches: 8       # 640 samples each (256 envs x 10 steps x 2 windows / 8)
  max_grad_norm: 1.0       # with the three keys below, keeps the worker's updates from blowing up once it grips or lifts
  obs_clip: 10.0           # normalised observations clipped to +-10: the first lifts are tens of standard deviations out
  obs_std_min: 0.01        # the normaliser's std floored at 1 cm (radians for joints)
  worker_mean: tanh        # the Gaussian's mean kept in the action box
  lr_schedule: linear      # both learning rates fall to 0 at total_steps: at a constant rate the last updates can undo a policy that lifts
  ent_coef: 0.01           # 10x the default: the worker's claw noise stays wide enough to try holding in the air
  log_std_min: -1.2        # floor under the worker's log std (std 0.30): a worker whose claw noise collapses while it grips never lifts
