# @package _global_
# Klimek et al.'s baseline, step 2 of 3: the gripper skill, a flat PPO run on r_gripper (eq. 16) alone
# from the states it meets in sequence: the open claw just above the object (env.near_start=1).
#   python -m hrl_mjx.train experiment=klimek_gripper run_dir=runs/gripper
mode: flat
tau: 8                    # rollout windows of 8 steps, as the manager of experiment=klimek
flat_reward: blended
flat_alpha: 0.0           # eq. 17 with alpha = 0: r_gripper
total_steps: 2000000
env:
  episode_length: 496     # as experiment=klimek (tau = 8): the skills observe the same episode progress
  near_start: 1.0        # every episode starts with the open claw above the object
