# @package _global_
# Klimek et al.'s baseline, step 2 of 3: the gripper skill, a flat PPO run on r_gripper (eq. 16) alone
# from the states it meets in sequence: the open claw just above the object (env.start=near_object).
#   python -m hrl_mjx.train experiment=klimek_gripper run_dir=runs/gripper
mode: flat
flat_reward: blended
flat_alpha: 0.0           # eq. 17 with alpha = 0: r_gripper
total_steps: 2000000
env:
  start: near_object
