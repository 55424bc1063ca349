# python -m hrl_mjx.render run_dir=RUN_DIR episodes=2
# python -m hrl_mjx.render traj=FILE.npz
defaults:
  - override hydra/job_logging: stdout
  - _self_

run_dir: ???              # a training run folder (holds config.yaml and checkpoints/)
traj: null                # instead of run_dir: an .npz of recorded episodes (s_qpos, s_qvel, s_alpha [T, E, ...], trajectory()'s arrays, as benchmarks/gpu_setup.sh's save_traj writes them on a GPU machine), every episode drawn here without JAX; out defaults to FILE_render/
episodes: 2               # deterministic episodes, one row each in the filmstrip, one after the other in the video
seed: 12345               # PRNG seed of the evaluation resets (the same default as evaluate: the same episodes)
checkpoint: latest        # latest | best
out: null                 # output folder; null: RUN_DIR/render
fps: 50                   # video frames per second; one frame per control step, so 50 is real time at env.ctrl_dt=0.02
width: 320                # frame width in pixels (even)
height: 240               # frame height in pixels (even)
camera: front             # a camera of arm_claw.xml (front) or free (MuJoCo's default view)
strip_frames: 8           # frames per episode in filmstrip.png, spread evenly from the first step to the last

hydra:
  run:
    dir: .               # Hydra creates this folder before main(): the current one, so that bad input writes nothing
  output_subdir: null    # no .hydra/ folder
  job_logging:
    root:
      level: WARNING     # hide jax's and orbax's INFO lines
