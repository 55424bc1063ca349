# @package _global_
# Baseline: flat PPO (no manager) on the env's own task reward, same budget as the paper's runs.
mode: flat
flat_reward: task
total_steps: 2000000
