# @package _global_
# Pick-and-place: grasp the box, carry it to a target drawn per episode (on the table or in the air) and
# hold it there; success is the box within 2 cm of the target, held, at the episode's last step.
#   python -m hrl_mjx.train experiment=pick_place run_dir=runs/pp && python -m hrl_mjx.evaluate run_dir=runs/pp episodes=1024
# The manager weighs three sub-tasks (reach, grasp, place) with a point of the simplex drawn from a
# Dirichlet every tau steps; the one worker is trained on the weighted sum of their rewards and sees the
# weights. The task's defaults (hrl_mjx/tasks/pick_place/config.py) already take experiment=solve's
# actions and grasp rewards; the training keys below are solve's, for a longer episode and budget.
defaults:
  - override /env: pick_place
task: pick_place
mode: hierarchical
tau: 10
envs: 256
total_steps: 8000000
lr: 1.0e-3
manager_lr: 1.0e-3
manager_reward: task        # the manager is paid the task reward: reach + grasp + lift + place terms
checkpoint_every: 50
env:
  move_cost: 0.02           # every reward pays 0.02 |xyz move|^2: pressing into the table is not free
  held_start: 0.25          # a quarter of the training episodes start with the box held, 1-8 cm up
  held_height: 0.08
algo:
  windows_per_iter: 2
  gamma: 0.97
  num_minibatches: 8        # 640 samples each (256 envs x 10 steps x 2 windows / 8)
  max_grad_norm: 1.0
  obs_clip: 10.0
  obs_std_min: 0.01
  worker_mean: tanh
  lr_schedule: linear
  ent_coef: 0.01
  log_std_min: -1.2
