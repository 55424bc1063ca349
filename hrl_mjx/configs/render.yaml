# python -m hrl_mjx.render run_dir=RUN_DIR episodes=2
# python -m hrl_mjx.render traj=FILE.npz
# Every key's default and meaning lives in hrl_mjx/render.py (RenderKeys); check_args there judges each value.
defaults:
  - render_keys
  - override hydra/job_logging: stdout
  - _self_

hydra:
  run:
    dir: .               # Hydra creates this folder before main(): the current one, so that bad input writes nothing
  output_subdir: null    # no .hydra/ folder
  job_logging:
    root:
      level: WARNING     # hide jax's and orbax's INFO lines
