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

import argparse
import dataclasses
import os
import sys


def measure(env, cfg, devices: list, iters: int) -> dict:
  """Steps/s of the data-parallel iteration over `devices` (mean over `iters` after the compiling call)."""
  import jax
  from common import timed

  from hrl_mjx import distributed

  dp = distributed.data_parallel(env, cfg, devices)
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


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--devices", type=int, nargs="+", default=None, help="device counts (default: 1, 2, 4, 8 up to those present)")
  p.add_argument("--envs-per-device", type=int, default=4096, help="weak scaling: envs on each device")
  p.add_argument("--envs", type=int, default=None, help="strong scaling: this global batch on every device count")
  p.add_argument("--tau", type=int, default=20)
  p.add_argument("--windows", type=int, default=4, help="manager decisions per iteration")
  p.add_argument("--minibatches", type=int, default=4)
  p.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="worker hidden layers")
  p.add_argument("--iters", type=int, default=5, help="timed iterations after the compiling one")
  p.add_argument("--episode-length", type=int, default=500)
  p.add_argument("--quick", action="store_true", help="tiny sizes on 4 fake CPU devices, for a smoke run")
  p.add_argument("--out", default=None)
  args = p.parse_args(argv)
  if args.quick:
    args.envs_per_device, args.envs, args.tau, args.windows, args.minibatches = 4, None, 5, 2, 2
    args.hidden, args.iters, args.episode_length = [16], 1, 20
    # Fake devices exist only if asked for before jax starts; a process that already runs jax
    # (a test session) measures the devices it has.
    if "jax" not in sys.modules:
      os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"

  import jax

  sys.path.insert(0, os.path.dirname(__file__))
  from common import report

  from hrl_mjx import distributed
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.tasks.grasp import GraspEnv

  available = jax.local_device_count()
  counts = args.devices or [n for n in (1, 2, 4, 8) if n <= available]
  if max(counts) > available:
    p.error(f"--devices {max(counts)}: only {available} devices here")
  env = GraspEnv(episode_length=args.episode_length)
  base = TrainConfig(tau=args.tau, windows_per_iter=args.windows, num_minibatches=args.minibatches,
                     worker_hidden=tuple(args.hidden), episode_length=args.episode_length)
  rows = []
  for n in counts:
    cfg = dataclasses.replace(base, envs=args.envs or args.envs_per_device * n)
    cfg.validate()
    distributed.check_batch(cfg, n)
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
