"""Data-parallel training speed on 1, 2, 4, 8 devices (those present): steps/s, speed-up over one
device and scaling efficiency (speed-up / devices), all in one process. Compile is timed apart.

    python benchmarks/scaling.py --quick                       # CPU, 4 fake devices: a smoke run
    python benchmarks/scaling.py --envs-per-device 4096        # a multi-GPU host, weak scaling
    python benchmarks/scaling.py --envs 16384                  # the same global batch on every count

Weak scaling (the default) gives every device the same envs, so the global batch grows with the
device count; --envs keeps the global batch fixed (strong scaling). Fake CPU devices
(--xla_force_host_platform_device_count, what --quick uses) share the host's cores: their
efficiency shows the partitioning's overhead, not what GPUs would do.
"""

import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from common import (QUICK_HELP, ArgumentParser, check_out_file, fill_sizes, flag_error, integer, refuse,  # noqa: E402
                    sizes_help, timed)  # common imports jax only when it measures or reports: --quick's fake devices need that


def measure(env, cfg, devices: list, iters: int) -> dict:
  """Steps/s of the data-parallel iteration over `devices` (mean over `iters` after the compiling call)."""
  import jax

  from hrl_mjx import distributed
  from hrl_mjx.trainer import make_trainer

  dp = distributed.data_parallel(lambda shard: make_trainer(env, cfg, shard), devices)
  state = dp.init(jax.random.PRNGKey(0))
  (state, _), first = timed(dp.iteration, state)
  total = 0.0
  for _ in range(iters):
    (state, _), dt = timed(dp.iteration, state)
    total += dt
  per_iter = total / iters
  return {"devices": len(devices), "envs": cfg.envs, "steps_per_iter": cfg.steps_per_iter,
          "compile_s": round(first - per_iter, 2), "iter_ms": round(1000 * per_iter, 1),
          "steps_per_s": round(cfg.steps_per_iter / per_iter, 1)}


SIZES = {"envs_per_device": 4096, "envs": None, "tau": 20, "windows": 4, "minibatches": 4, "hidden": [256, 256],
         "iters": 5, "episode_length": 500}
QUICK_SIZES = {"envs_per_device": 4, "tau": 5, "windows": 2, "minibatches": 2, "hidden": [16], "iters": 1,
               "episode_length": 20}
# The TrainConfig (and env) keys each flag sets, to name the flag in a refusal.
FLAGS = {"tau": "--tau", "windows_per_iter": "--windows", "num_minibatches": "--minibatches",
         "worker_hidden": "--hidden", "episode_length": "--episode-length"}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  size = lambda dest: sizes_help(SIZES, QUICK_SIZES, dest)  # noqa: E731
  p.add_argument("--devices", type=integer(1), nargs="+", default=None, help="device counts (default: 1, 2, 4, 8 up to those present)")
  p.add_argument("--envs-per-device", type=integer(1), help=f"weak scaling: envs on each device ({size('envs_per_device')})")
  p.add_argument("--envs", type=integer(1), default=None, help="strong scaling: this global batch on every device count")
  p.add_argument("--tau", type=integer(1), help=size("tau"))
  p.add_argument("--windows", type=integer(1), help=f"manager decisions per iteration ({size('windows')})")
  p.add_argument("--minibatches", type=integer(1), help=size("minibatches"))
  p.add_argument("--hidden", type=integer(1), nargs="+", help=f"worker hidden layers ({size('hidden')})")
  p.add_argument("--iters", type=integer(1), help=f"timed iterations after the compiling one ({size('iters')})")
  p.add_argument("--episode-length", type=integer(1), help=size("episode_length"))
  p.add_argument("--quick", action="store_true", help=f"4 fake CPU devices and {QUICK_HELP}")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/scaling_<platform>.json)")
  args = p.parse_args(argv)
  fill_sizes(args, SIZES, QUICK_SIZES)
  check_out_file(args.out)
  # Fake devices exist only if asked for before jax starts; a process that already runs jax (a test session)
  # measures the devices it has.
  if args.quick and "jax" not in sys.modules:
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"

  import jax
  from common import report

  from hrl_mjx import distributed
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.tasks.grasp import GraspEnv
  from hrl_mjx.tasks.grasp.env import default_config

  available = jax.local_device_count()
  counts = args.devices or [n for n in (1, 2, 4, 8) if n <= available]
  if max(counts) > available:
    refuse(f"--devices {max(counts)}: allowed are device counts up to {available} (the devices here)")
  base = TrainConfig(tau=args.tau, windows_per_iter=args.windows, num_minibatches=args.minibatches,
                     worker_hidden=tuple(args.hidden), episode_length=args.episode_length)
  cfgs = []
  for n in counts:  # every count's config checked before the first is measured
    cfg = dataclasses.replace(base, envs=args.envs or args.envs_per_device * n)
    try:
      dataclasses.replace(default_config(), episode_length=args.episode_length)
      cfg.validate()
      distributed.check_batch(cfg, n)
    except ValueError as e:
      refuse(flag_error(e, FLAGS | ({"envs": "--envs"} if args.envs else {})) + f" (--devices {n})")
    cfgs.append(cfg)
  env = GraspEnv(episode_length=args.episode_length)
  rows = []
  for n, cfg in zip(counts, cfgs):
    rows.append(measure(env, cfg, distributed.select_devices(n), args.iters))
  one = next((r for r in rows if r["devices"] == 1), None)
  for r in rows:
    # Weak scaling: ideal is n times the one-device steps/s; strong scaling too, at a fixed batch.
    r["speedup"] = round(r["steps_per_s"] / one["steps_per_s"], 3) if one else None
    r["efficiency"] = round(r["speedup"] / r["devices"], 3) if one else None
  fake = jax.devices()[0].platform == "cpu" and available > 1
  report("scaling", rows, args.out, scaling="strong" if args.envs else "weak", envs_per_device=args.envs_per_device,
         tau=args.tau, windows=args.windows, minibatches=args.minibatches, hidden=args.hidden,
         episode_length=args.episode_length, fake_cpu_devices=fake)
  return rows


if __name__ == "__main__":
  main()
