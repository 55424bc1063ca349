# @package _global_
# Klimek et al.'s baseline, step 1 of 3: the reacher skill, a flat PPO run on r_reacher (eq. 15) alone
# from the paper's start states (arm at home, object away from the hand).
#   python -m hrl_mjx.train experiment=klimek_reacher run_dir=runs/reacher
mode: flat
tau: 8                    # rollout windows of 8 steps, as the manager of experiment=klimek
flat_reward: blended
flat_alpha: 1.0           # eq. 17 with alpha = 1: r_reacher
total_steps: 2000000
env:
  episode_length: 496     # as experiment=klimek (tau = 8): the skills observe the same episode progress
  near_start: 0.0
