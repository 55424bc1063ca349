"""Training speed side by side, in one process: raw GraspEnv.step, our hierarchical and flat trainer,
and brax's own `ppo.train` on GraspEnv at matched settings. Compile is timed apart.

    python benchmarks/throughput.py --quick                                   # CPU, tiny, for CI
    python benchmarks/throughput.py --envs 512 1024 2048 4096 8192 16384      # GPU sweep

Matching (per iteration = one brax training step): every env runs `tau * windows` steps (brax's
unroll_length), the batch is split into `minibatches` minibatches (brax: batch_size = envs /
minibatches) for `epochs` passes (num_updates_per_batch), the worker's and brax's networks have the
same hidden layers, observations are normalised in both, brax's evaluation is off.
"""

import dataclasses
import functools
import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from hrl_mjx import brax_compat  # noqa: E402
from common import (QUICK_HELP, ArgumentParser, check_out_file, fill_sizes, flag_error, integer, refuse,  # noqa: E402
                    report, sizes_help, timed)
from env_throughput import measure as env_measure  # noqa: E402

from hrl_mjx.config import TrainConfig  # noqa: E402
from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402
from hrl_mjx.tasks.grasp.env import default_config  # noqa: E402
from hrl_mjx.trainer import make_trainer  # noqa: E402


def max_difference(a, b) -> float:
  """Largest absolute difference between two pytrees of the same structure (RNG keys as their data)."""
  def data(x):
    return np.asarray(jax.random.key_data(x) if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) else x, np.float64)
  return max(float(np.max(np.abs(data(x) - data(y)), initial=0.0)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def measure_ours(env, cfg: TrainConfig, iters: int) -> dict:
  """Steps/s of our jitted training iteration (mean over `iters` after the compiling call); then the same
  1 + iters iterations again from the same seed, in the same process: `repeat_max_diff` is the largest
  difference between the two final states (params, optimisers, normaliser, envs, RNG), 0 if bit for bit."""
  trainer = make_trainer(env, cfg)
  init = trainer.init  # outside jit, as train.run calls it: the CLI's cached programs
  state = init(jax.random.PRNGKey(0))
  iteration = jax.jit(trainer.iteration, donate_argnums=0)
  (state, _), first = timed(iteration, state)
  total = 0.0
  for _ in range(iters):
    (state, _), dt = timed(iteration, state)
    total += dt
  per_iter = total / iters
  again = init(jax.random.PRNGKey(0))
  for _ in range(1 + iters):
    again, _ = iteration(again)
  return {"compile_s": round(first - per_iter, 2), "iter_s": round(per_iter, 4),
          "steps_per_s": round(cfg.steps_per_iter / per_iter, 1), "repeat_max_diff": max_difference(state, again)}


def measure_brax(env, cfg: TrainConfig, iters: int, epochs: int = 3) -> dict:
  """Steps/s of brax's ppo.train at the settings of `cfg`: its own `training/sps` of the third of
  three training epochs (the first includes compile; measured on CPU, the second compiles again,
  as its inputs now come out of brax's pmap). epochs=1 (--quick): one epoch, compile included, which
  shows that brax trains the env; its rate is no figure."""
  brax_compat.install()
  from brax.training.agents.ppo import networks as ppo_networks
  from brax.training.agents.ppo import train as ppo

  unroll = cfg.tau * cfg.windows_per_iter
  batch_size = cfg.envs // cfg.num_minibatches
  per_step = batch_size * cfg.num_minibatches * unroll
  sps = []
  start = time.perf_counter()
  ppo.train(
      environment=env, num_timesteps=epochs * iters * per_step, episode_length=env.config.episode_length,
      num_envs=cfg.envs, batch_size=batch_size, num_minibatches=cfg.num_minibatches, unroll_length=unroll,
      num_updates_per_batch=cfg.epochs, learning_rate=cfg.lr, entropy_cost=cfg.ent_coef,
      discounting=cfg.gamma, gae_lambda=cfg.gae_lambda, clipping_epsilon=cfg.clip_eps,
      normalize_observations=True, num_evals=epochs + 1, run_evals=False, seed=0,
      progress_fn=lambda step, m: sps.append(m["training/sps"]),
      network_factory=functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=cfg.worker_hidden,
                                        value_hidden_layer_sizes=cfg.worker_hidden))
  wall = time.perf_counter() - start
  epoch_s = iters * per_step / sps[-1]
  return {"compile_s": round(wall - epochs * epoch_s, 2) if epochs > 1 else None, "iter_s": round(epoch_s / iters, 4),
          "steps_per_s": round(sps[-1], 1)}


SIZES = {"envs": [4096], "tau": 20, "windows": 4, "minibatches": 4, "epochs": 4, "hidden": [256, 256], "iters": 5,
         "episode_length": 500}
# The tests' tiny CLI config (tests/cli_utils.py TINY): its compiled init and iteration are cached (init holds the
# learning rates, as optax keeps them in the optimiser state).
QUICK_SIZES = {"envs": [32], "tau": 10, "windows": 5, "minibatches": 4, "epochs": 4, "hidden": [64, 64], "iters": 1,
               "episode_length": 50}
# The TrainConfig (and env) keys each flag sets, to name the flag in a refusal.
FLAGS = {"envs": "--envs", "tau": "--tau", "windows_per_iter": "--windows", "num_minibatches": "--minibatches",
         "epochs": "--epochs", "worker_hidden": "--hidden", "episode_length": "--episode-length"}


def configs(args, manager_hidden, rates) -> list[TrainConfig]:
  """The TrainConfig of each --envs, every one checked (with the env's episode length) before anything is built:
  one line naming the flag, the value and what is allowed, exit code 2."""
  try:
    dataclasses.replace(default_config(), episode_length=args.episode_length)
  except ValueError as e:
    refuse(flag_error(e, FLAGS))
  cfgs = []
  for n in args.envs:
    cfg = TrainConfig(envs=n, tau=args.tau, windows_per_iter=args.windows, num_minibatches=args.minibatches,
                      epochs=args.epochs, worker_hidden=tuple(args.hidden), manager_hidden=manager_hidden,
                      episode_length=args.episode_length, **rates)
    try:
      cfg.validate()
    except ValueError as e:
      refuse(flag_error(e, FLAGS))
    if "brax" not in args.skip and n % args.minibatches:
      refuse(f"--envs {n}: allowed with --minibatches {args.minibatches} are its multiples (brax's batch_size is "
             f"envs / minibatches; or --skip brax)")
    cfgs.append(cfg)
  return cfgs


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  size = lambda dest: sizes_help(SIZES, QUICK_SIZES, dest)  # noqa: E731
  p.add_argument("--envs", type=integer(1), nargs="+", help=size("envs"))
  p.add_argument("--tau", type=integer(1), help=size("tau"))
  p.add_argument("--windows", type=integer(1), help=f"manager decisions per iteration (unroll = tau * windows; {size('windows')})")
  p.add_argument("--minibatches", type=integer(1), help=size("minibatches"))
  p.add_argument("--epochs", type=integer(1), help=size("epochs"))
  p.add_argument("--hidden", type=integer(1), nargs="+", help=f"worker (and brax) hidden layers ({size('hidden')})")
  p.add_argument("--iters", type=integer(1), help=f"timed iterations after the compiling one ({size('iters')})")
  p.add_argument("--episode-length", type=integer(1), help=size("episode_length"))
  p.add_argument("--skip", nargs="*", default=[], choices=["raw", "hierarchical", "flat", "brax"])
  p.add_argument("--quick", action="store_true", help=QUICK_HELP)
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/throughput_<platform>.json)")
  args = p.parse_args(argv)
  fill_sizes(args, SIZES, QUICK_SIZES)
  manager_hidden, rates = ((16,), {"lr": 5e-4, "manager_lr": 1e-3}) if args.quick else ((64, 64), {})
  cfgs = configs(args, manager_hidden, rates)
  check_out_file(args.out)
  env = GraspEnv(episode_length=args.episode_length)
  rows = []
  for n, cfg in zip(args.envs, cfgs):
    found = {}
    if "raw" not in args.skip:
      raw = env_measure(env, n, args.tau * args.windows)
      found["raw env.step"] = {"compile_s": raw["compile_s"], "iter_s": raw["run_s"], "steps_per_s": raw["steps_per_s"]}
      print(f"envs={n} raw env.step: {found['raw env.step']}", flush=True)
    for mode in ("hierarchical", "flat"):
      if mode not in args.skip:
        found[mode] = measure_ours(env, dataclasses.replace(cfg, mode=mode), args.iters)
        print(f"envs={n} {mode}: {found[mode]}", flush=True)  # as measured: a run cut short keeps these
    if "brax" not in args.skip:
      found["brax ppo.train"] = measure_brax(env, cfg, args.iters, epochs=1 if args.quick else 3)
    for name, r in found.items():
      row = {"trainer": name, "envs": n, **r}
      for ref in ("raw env.step", "brax ppo.train"):
        if ref in found and name != ref:
          row["vs_" + ref.split()[0]] = round(r["steps_per_s"] / found[ref]["steps_per_s"], 3)
        else:
          row["vs_" + ref.split()[0]] = None
      row.setdefault("repeat_max_diff", None)  # measured for our trainers only
      rows.append(row)
  report("throughput", rows, args.out, tau=args.tau, windows=args.windows, minibatches=args.minibatches,
         epochs=args.epochs, hidden=args.hidden, episode_length=args.episode_length)
  return rows


if __name__ == "__main__":
  main()
