# @package _global_
# Paper experiment 2 (section 5.2): biased alpha'_n = max(alpha_n - b, 0) after N steps, b = 0.5, N = 100.
#   python -m hrl_mjx.train experiment=paper_exp2 -m tau=5,10,20
mode: hierarchical
alpha_bias: 0.5
bias_after: 100
manager_reward: blended
total_steps: 2000000
env:
  episode_length: 500
