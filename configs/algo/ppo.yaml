# PPO (eq. 14) with GAE (eq. 11), the same algorithm at both levels.
windows_per_iter: 4       # manager decisions per env per iteration: the rollout is windows_per_iter * tau steps
gamma: 0.99               # worker discount per env step
manager_gamma: null       # manager discount per decision; null: gamma ** tau (semi-MDP)
gae_lambda: 0.95          # GAE lambda, both levels
clip_eps: 0.2             # PPO clip range, both levels
vf_coef: 0.5              # value loss weight
ent_coef: 1.0e-3          # worker entropy bonus
manager_ent_coef: 1.0e-3  # manager entropy bonus
value_clip: null          # PPO2-style value clipping range; null: off
lr_schedule: constant     # constant | linear: both levels' learning rates fall linearly to 0 at total_steps (CleanRL's anneal_lr); a resume to a larger total_steps raises the rate again, to 1 - updates done / the new total
epochs: 4                 # passes over each iteration's batch
num_minibatches: 4        # minibatches per pass (same count for both levels); must divide envs * windows_per_iter
max_grad_norm: null       # global gradient-norm clip of each level (actor + critic); null: off, as in brax
normalize_obs: true       # running mean/std normalisation of observations
obs_clip: null            # clip normalised observations to [-obs_clip, obs_clip]; null: off (brax's default)
obs_std_min: 1.0e-6       # floor of the normaliser's std (brax's default); e.g. 0.01 keeps a first lift of the object in range
normalize_advantage: true # standardise advantages per batch
worker_hidden: [256, 256] # worker actor and critic hidden layers
manager_hidden: [64, 64]  # manager actor and critic hidden layers
init_log_std: -1.0        # worker's initial Gaussian log std, in action units ([-1, 1] spans a joint's range)
log_std_min: null         # floor under the worker's log std, e.g. -1.5 (std 0.22): its entropy cannot collapse below it; null: off (CleanRL)
worker_mean: linear       # linear: the worker Gaussian's mean is unbounded (CleanRL) | tanh: kept inside the action box [-1, 1]
