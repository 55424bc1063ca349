# python -m hrl_mjx.evaluate run_dir=RUN_DIR episodes=N
# Every key's default and meaning lives in hrl_mjx/evaluate.py (EvalKeys); check_args there judges each value.
defaults:
  - evaluate_keys
  - override hydra/job_logging: stdout
  - _self_

hydra:
  run:
    dir: .               # Hydra creates this folder before main(): the current one, so that bad input writes nothing
  output_subdir: null    # no .hydra/ folder
  job_logging:
    root:
      level: WARNING     # hide jax's and orbax's INFO lines
