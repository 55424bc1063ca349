task: pick_place
run_dir: OUT/flat_task/2
resume: null
overwrite: false
logger: tensorboard
wandb_project: hrl_mjx
devices: null
distributed:
  coordinator_address: ${oc.env:JAX_COORDINATOR_ADDRESS,null}
  num_processes: ${oc.decode:${oc.env:JAX_NUM_PROCESSES,1}}
  process_id: ${oc.decode:${oc.env:JAX_PROCESS_ID,0}}
tau: 10
envs: 256
total_steps: 8000000
seed: 2
mode: flat
alpha_bias: 0.0
bias_after: 100
lr: 0.001
manager_lr: 0.001
manager_reward: task
manager_action: beta
reacher_run: null
gripper_run: null
skill_runs: null
worker_sees_alpha: true
flat_reward: task
flat_alpha: 0.5
flat_alpha_schedule: constant
flat_subtask: null
log_every: 1
checkpoint_every: 50
env:
  episode_length: 250
  ctrl_dt: 0.02
  sim_dt: 0.005
  solver: newton
  solver_iterations: 5
  ls_iterations: 8
  finger_damping: 1.0
  physics_precision: default
  object_x:
  - 0.25
  - 0.42
  object_y:
  - -0.15
  - 0.15
  object_yaw_noise: 0.0
  min_start_dist: 0.12
  home_hand:
  - 0.22
  - 0.0
  - 0.14
  home_noise: 0.05
  near_start: 0.0
  near_height: 0.06
  near_noise: 0.02
  held_start: 0.25
  held_height: 0.08
  c1: -1.0
  c2: 1.0
  c3: -2.0
  reach_eps: 0.02
  lift_height: 0.05
  w_reach: 1.0
  w_grasp: 1.0
  w_lift: 2.0
  reach_scale: 10.0
  grip_grasp: 1.0
  grip_lift: 4.0
  reach_shape: tanh
  grip_close_radius: 0.03
  action_mode: cartesian
  hand_step: 0.01
  move_cost: 0.02
  wall_cost: 0.0
  obs_contact: false
  target_x:
  - 0.25
  - 0.42
  target_y:
  - -0.15
  - 0.15
  target_min_dist: 0.08
  target_air: 0.5
  target_height:
  - 0.05
  - 0.15
  place_tolerance: 0.02
  place_scale: 10.0
  w_place: 4.0
algo:
  lr_schedule: linear
  windows_per_iter: 2
  gamma: 0.97
  manager_gamma: null
  gae_lambda: 0.95
  clip_eps: 0.2
  vf_coef: 0.5
  ent_coef: 0.01
  manager_ent_coef: 0.001
  value_clip: null
  epochs: 4
  num_minibatches: 8
  max_grad_norm: 1.0
  normalize_obs: true
  obs_clip: 10.0
  obs_std_min: 0.01
  normalize_advantage: true
  worker_hidden:
  - 256
  - 256
  manager_hidden:
  - 64
  - 64
  init_log_std: -1.0
  log_std_min: -1.2
  worker_mean: tanh
