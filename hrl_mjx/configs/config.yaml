# hrl_mjx training config. Every key's default and meaning lives in a dataclass (hrl_mjx/cli.py
# registers them as Hydra structured configs): top-level and algo.* keys in hrl_mjx/config.py
# (TrainConfig), env.* keys in the task's config (grasp: hrl_mjx/tasks/grasp/config.py), the run keys
# in hrl_mjx/cli.py (RunKeys). Any key can be set on the command line:
#   python -m hrl_mjx.train tau=20 envs=512
#   python -m hrl_mjx.train -m tau=5,10,20          (one run per tau, in RUN_DIR/<job number>)
#   python -m hrl_mjx.train resume=RUN_DIR total_steps=4000000
#   python -m hrl_mjx.train task=my_pkg.my_task:MyTask mode=flat   (a task of your own: docs/tasks.md)
#   python -m hrl_mjx.train --cfg job                (the composed config, every key)
defaults:
  - hrl_mjx_schema        # the keys and their defaults (structured config)
  - env: grasp            # the task's settings; task=NAME picks them (hrl_mjx.tasks)
  - algo: ppo             # PPO/GAE settings of both levels
  - _self_
  - experiment: null      # optional preset overriding any of the above (experiment/)
  - override hydra/job_logging: stdout   # log to the terminal; the run folder gets metrics, not logs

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
