# @package _global_
# Paper experiment 1 (section 5.2): plain alpha_n from the manager, no bias. Sweep tau with
#   python -m hrl_mjx.train experiment=paper_exp1 -m tau=5,10,20
# Budget: the paper's 4000 episodes of 500 steps = 2,000,000 env steps.
mode: hierarchical
alpha_bias: 0.0
manager_reward: blended   # the reading under which the paper's alpha hovers at 0.5-0.6
total_steps: 2000000
env:
  episode_length: 500
