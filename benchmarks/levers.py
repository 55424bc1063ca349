"""Physics speed levers, one at a time: raw GraspEnv.step steps/s of each solver setting, and
whether the scripted grasp still lifts the box with it.

    python benchmarks/levers.py --envs 64                # CPU: ratios only
    python benchmarks/levers.py --envs 4096              # GPU

Each variant is a set of env keys (GraspConfig), so a lever that pays can be switched on from the CLI
(`env.solver_iterations=3`). Steps/s is `env_throughput.measure` (random actions, scan of --steps
control steps), measured in this one process, so the `/ base` column compares like with like. `grasp`
is the share of --grasp-envs envs in which the scripted grasp (hrl_mjx.tasks.grasp.scripted) ends with the box
lifted and held (`success`) after 200 control steps: a lever that breaks the physics shows there.
"""

import dataclasses
import os
import sys

import jax

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, check_out_file, integer, refuse, report  # noqa: E402
from env_throughput import measure  # noqa: E402

from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402
from hrl_mjx.tasks.grasp.env import default_config  # noqa: E402
from hrl_mjx.tasks.grasp.scripted import scripted_action  # noqa: E402

VARIANTS = {
    "base": {},
    "iters3_ls4": {"solver_iterations": 3, "ls_iterations": 4},
    "iters1_ls1": {"solver_iterations": 1, "ls_iterations": 1},
    "cg": {"solver": "cg"},
    "dt10ms": {"sim_dt": 0.01},  # 2 physics steps per 20 ms control step instead of 4
    "dt10ms_iters3_ls4": {"sim_dt": 0.01, "solver_iterations": 3, "ls_iterations": 4},
    "f32": {"physics_precision": "highest"},  # full float32 dots (a GPU's default is TF32; a CPU's is this)
}


def scripted_success(env: GraspEnv, num_envs: int, steps: int = 200) -> float:
  """Share of envs where the scripted grasp ends with the object lifted and held."""
  policy = jax.vmap(lambda s: scripted_action(env, s))

  @jax.jit
  def run(key):
    state = jax.vmap(env.reset)(jax.random.split(key, num_envs))
    state = jax.lax.fori_loop(0, steps, lambda _, s: jax.vmap(env.step)(s, policy(s)), state)
    return state.metrics["success"].mean()

  return float(run(jax.random.PRNGKey(7)))


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", type=integer(1), default=64)
  p.add_argument("--steps", type=integer(1), default=100, help="scan length (control steps) of the timed rollout")
  p.add_argument("--grasp-envs", type=integer(1), default=16)
  p.add_argument("--only", nargs="+", choices=list(VARIANTS), help="run only these variants")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/levers_<platform>.json)")
  args = p.parse_args(argv)
  for name in args.only or VARIANTS:  # every variant's env keys, before the first is measured
    try:
      dataclasses.replace(default_config(), **VARIANTS[name])
    except (TypeError, ValueError) as e:
      refuse(f"variant {name}: {e}")
  check_out_file(args.out)
  rows = []
  for name in args.only or VARIANTS:
    env = GraspEnv(**VARIANTS[name])
    row = {"variant": name, **measure(env, args.envs, args.steps)}
    row["grasp"] = round(scripted_success(env, args.grasp_envs), 3)
    if rows and rows[0]["variant"] == "base":
      row["/ base"] = round(row["steps_per_s"] / rows[0]["steps_per_s"], 2)
    else:
      row["/ base"] = 1.0 if name == "base" else None
    rows.append(row)
    print(row, flush=True)
  report("levers", rows, args.out, variants={k: VARIANTS[k] for k in args.only or VARIANTS})
  return rows


if __name__ == "__main__":
  main()
