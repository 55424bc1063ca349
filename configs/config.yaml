# hrl_mjx training config. Any key can be set on the command line:
#   python -m hrl_mjx.train tau=20 envs=512
#   python -m hrl_mjx.train -m tau=5,10,20          (one run per tau, in RUN_DIR/<job number>)
#   python -m hrl_mjx.train resume=RUN_DIR total_steps=4000000
defaults:
  - env: grasp            # the task and its reward constants (configs/env/)
  - algo: ppo             # PPO/GAE settings of both levels (configs/algo/)
  - _self_                # this file's keys; before the experiment, so that a preset overrides them
  - experiment: null      # optional preset overriding any of the above (configs/experiment/)
  - override hydra/job_logging: stdout   # log to the terminal; the run folder gets metrics, not logs

tau: 20                   # worker steps per manager decision (paper: 5, 10, 20); must divide env.episode_length
envs: 512                 # parallel environments
total_steps: 2000000      # environment steps to train for (all envs together)
seed: 0                   # PRNG seed of params, env resets and sampling
mode: hierarchical        # hierarchical: manager picks alpha every tau steps | flat: one PPO policy, no manager
alpha_bias: 0.0           # b of section 4: alpha' = max(alpha - b, 0) once t >= bias_after; 0 turns it off (paper exp. 2: 0.5)
bias_after: 100           # N of section 4, counted in env steps since the episode start
lr: 3.0e-4                # worker learning rate (Adam)
manager_lr: 3.0e-4        # manager learning rate (Adam)
manager_reward: task      # what the manager's window reward sums: task (env reward) | blended (eq. 17, the worker's)
manager_action: beta      # beta: alpha in (0, 1) from a Beta (the paper) | choice: alpha in {0, 1}, a hard pick of r_reacher or r_gripper
reacher_run: null         # with gripper_run, Klimek et al.'s baseline: folders of two flat runs whose workers act, frozen, for alpha = 1 / 0 (experiment=klimek)
gripper_run: null
worker_sees_alpha: true   # append the current alpha to the worker's observation
flat_reward: task         # flat mode only: task (env reward) | blended (eq. 17 with flat_alpha / the schedule)
flat_alpha: 0.5           # flat mode, blended, constant schedule: the fixed alpha
flat_alpha_schedule: constant  # flat mode, blended: constant | linear (alpha from 1 at t=0 to 0 at the episode end)
log_every: 1              # iterations between metrics rows (CSV and TensorBoard)
checkpoint_every: 10      # iterations between `latest` checkpoints (one is also written at the end)
run_dir: runs/${now:%Y-%m-%d_%H-%M-%S}  # where config, metrics, TensorBoard events and checkpoints go
resume: null              # a run folder to continue from its latest checkpoint (its config is reused)
overwrite: false          # allow training into a run_dir that already holds a run
devices: null             # data parallelism: null uses all local devices (GPUs), N the first N; envs and the minibatches must split evenly over them
distributed:              # several hosts: one process per host, all started with the same command (README: several GPUs / several hosts)
  coordinator_address: ${oc.env:JAX_COORDINATOR_ADDRESS,null}   # host:port of process 0, reachable from every host; or env JAX_COORDINATOR_ADDRESS
  num_processes: ${oc.decode:${oc.env:JAX_NUM_PROCESSES,1}}      # processes in the run (1: single host); or env JAX_NUM_PROCESSES
  process_id: ${oc.decode:${oc.env:JAX_PROCESS_ID,0}}            # this process, 0 .. num_processes - 1 (0 writes the run folder); or env JAX_PROCESS_ID

hydra:
  run:
    dir: ${hrl_run_dir:${resume},${run_dir}}
  sweep:
    dir: ${run_dir}
    subdir: ${hydra.job.num}
  output_subdir: null    # no .hydra/ folder: the resolved config is written as RUN_DIR/config.yaml
  job_logging:
    root:
      level: WARNING     # hide jax's and orbax's INFO lines
