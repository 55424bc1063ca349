# @package _global_
# Klimek et al.'s baseline, step 3 of 3 (paper section 3): the two skills, frozen, and a manager that
# picks one of them (a hard choice) every tau = 8 steps, trained with PPO on the env's task reward.
#   python -m hrl_mjx.train experiment=klimek reacher_run=runs/reacher gripper_run=runs/gripper
# tau = 8 does not divide the paper's 500 steps: the episodes here last 496 (62 decisions).
mode: hierarchical
tau: 8
manager_action: choice
manager_reward: task
alpha_bias: 0.0
reacher_run: ${hrl_required:reacher_run,'the run folder of experiment=klimek_reacher'}
gripper_run: ${hrl_required:gripper_run,'the run folder of experiment=klimek_gripper'}
total_steps: 2000000
env:
  episode_length: 496
  near_start: 0.0
