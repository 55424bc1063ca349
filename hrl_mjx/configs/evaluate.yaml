# python -m hrl_mjx.evaluate run_dir=RUN_DIR episodes=N
defaults:
  - override hydra/job_logging: stdout
  - _self_

run_dir: ???              # a training run folder (holds config.yaml and checkpoints/)
episodes: 16              # episodes (deterministic unless sample=true), all run in parallel, fresh random object positions
seed: 12345               # PRNG seed of the evaluation resets (and, with sample=true, of the actions) (kept apart from training seeds)
checkpoint: latest        # latest | best (writes RUN_DIR/eval_best/)
sample: false             # true: actions drawn from the policies as in training (writes RUN_DIR/eval_sampled/, or eval_best_sampled/), not their means
near_start: 0.0           # share of episodes starting near the object: 0 the paper's home starts (whatever the run trained on) | null as in training

hydra:
  run:
    dir: .               # Hydra creates this folder before main(): the current one, so that bad input writes nothing
  output_subdir: null    # no .hydra/ folder
  job_logging:
    root:
      level: WARNING     # hide jax's and orbax's INFO lines
