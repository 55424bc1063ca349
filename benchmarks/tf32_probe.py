"""The GPU's TF32 physics, emulated on a CPU: how far it moves the grasp scene and a trained policy.

    python benchmarks/tf32_probe.py                                   # the physics alone
    python benchmarks/tf32_probe.py --runs RUN_DIR [RUN_DIR ...]      # and each run's policy
    python benchmarks/tf32_probe.py --train run_dir=R experiment=solve seed=2 [env.physics_precision=highest]
    python benchmarks/tf32_probe.py --train resume=R                  # continue a stopped --train run

On an H100 or H200, JAX computes a float32 dot at its default precision in TF32: each input is rounded
to a 10-bit mantissa (float32 keeps 23). A CPU computes it in full float32. MJX sets no precision of its
own, so the scene's physics runs at TF32 on the GPU unless `env.physics_precision=highest`. This script
rounds both inputs of every float32 dot in the physics (reset and step, the scope of
`env.physics_precision`) to TF32, round to nearest even, and compares against the CPU's float32:

- divergence: the same starts and the same random actions, max |qpos difference| over --envs envs
  (metres or radians) after 1, 10, 50 and 200 control steps;
- scripted grasp: the share of --envs envs where `hrl_mjx.tasks.grasp.scripted` ends with the box lifted and
  held after 200 control steps, under each;
- with --runs: each run's deterministic policy (its networks in float32), --episodes episodes from the
  paper's home starts, under each physics; nothing is written into the run folders.
- with --train OVERRIDES: `python -m hrl_mjx.train OVERRIDES` as a GPU would compute it, every float32 dot
  at the default precision (networks, their gradients and the physics) rounded to TF32, and a dot at a
  higher precision (the physics under env.physics_precision=highest) kept in float32; then --episodes
  deterministic episodes from home under the same emulation (`hrl_mjx.evaluate`, into RUN_DIR/eval/).
  The same overrides without the emulation are the CPU's float32 control.

The emulation is an upper bound on the GPU's rounding: XLA on a GPU computes a matrix-vector product
(and other dots it rewrites as a multiply and a reduction) in full float32, whatever the precision.
"""

import argparse
import contextlib
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import report  # noqa: E402

from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402
from hrl_mjx.tasks.grasp.scripted import scripted_action  # noqa: E402

CHECKPOINTS = (1, 10, 50, 200)  # control steps at which the divergence is read


def to_tf32(x: jax.Array) -> jax.Array:
  """x rounded to TF32 (8-bit exponent, 10-bit mantissa, round to nearest even), kept as float32.
  `lax.reduce_precision` has JAX's derivative rules, so gradients flow through it as through identity."""
  if x.dtype != jnp.float32:
    return x
  return jax.lax.reduce_precision(x, exponent_bits=8, mantissa_bits=10)


def at_default_precision(precision) -> bool:
  """Whether a dot_general's `precision` parameter is the default, which a GPU computes in TF32: unset,
  or DEFAULT for both inputs. A dot traced under `jax.default_matmul_precision("highest")` (the physics
  under env.physics_precision=highest) or given HIGHEST (two dots of MJX's convex collision) is not."""
  return precision is None or precision == (jax.lax.Precision.DEFAULT, jax.lax.Precision.DEFAULT)


@contextlib.contextmanager
def emulate_tf32():
  """While tracing inside it, every dot_general at the default precision rounds its float32 inputs to TF32,
  as a GPU does; a dot at a higher precision stays in float32.

  jnp.dot, jnp.matmul and the like are jitted functions whose traces JAX caches by input shape, so the
  caches are cleared on the way in (a float32 trace would be reused without the rounding) and out."""
  from jax._src.lax import lax as lax_internal

  prim = lax_internal.dot_general_p
  bind = prim.bind
  def tf32_bind(lhs, rhs, **params):
    if at_default_precision(params.get("precision")):
      lhs, rhs = to_tf32(lhs), to_tf32(rhs)
    return bind(lhs, rhs, **params)

  prim.bind = tf32_bind
  jax.clear_caches()
  try:
    yield
  finally:
    prim.bind = bind
    jax.clear_caches()


class TF32GraspEnv(GraspEnv):
  """GraspEnv whose physics (reset's kinematics, step's substeps) is traced under emulate_tf32."""

  def _precision(self):
    return emulate_tf32()


def rollout_qpos(env: GraspEnv, num_envs: int, steps: int, policy: str) -> tuple[np.ndarray, float]:
  """qpos [len(CHECKPOINTS), envs, nq] at CHECKPOINTS, and the final success share, for one policy:
  random (uniform actions from a fixed key) or scripted."""
  scripted = jax.vmap(lambda s: scripted_action(env, s))

  @jax.jit
  def run(key):
    state = jax.vmap(env.reset)(jax.random.split(key, num_envs))
    keys = jax.random.split(jax.random.PRNGKey(1), steps)

    def body(s, k):
      a = (jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0) if policy == "random"
           else scripted(s))
      s = jax.vmap(env.step)(s, a)
      return s, s.pipeline_state.qpos

    state, qpos = jax.lax.scan(body, state, keys)
    return qpos[jnp.array(CHECKPOINTS) - 1], state.metrics["success"].mean()

  qpos, success = run(jax.random.PRNGKey(7))
  return np.asarray(qpos), float(success)


def physics_rows(env_cfg, num_envs: int) -> list[dict]:
  """One row per policy (random, scripted): divergence at CHECKPOINTS and success under each physics."""
  envs = {"f32": GraspEnv(env_cfg), "tf32": TF32GraspEnv(env_cfg)}
  rows = []
  for policy in ("random", "scripted"):
    out = {name: rollout_qpos(env, num_envs, max(CHECKPOINTS), policy) for name, env in envs.items()}
    diff = np.abs(out["f32"][0] - out["tf32"][0]).max(axis=(1, 2))
    rows.append({"policy": policy, "envs": num_envs,
                 **{f"max_dqpos_{t}": float(d) for t, d in zip(CHECKPOINTS, diff)},
                 "success_f32": out["f32"][1], "success_tf32": out["tf32"][1]})
  return rows


def policy_row(run_dir: str, episodes: int, seed: int) -> dict:
  """A run's deterministic policy under float32 and TF32-emulated physics (home starts, as evaluate)."""
  from hrl_mjx.evaluate import load_run, summarize

  row = {"run_dir": os.path.abspath(run_dir), "episodes": episodes}
  for name, env_cls in (("f32", GraspEnv), ("tf32", TF32GraspEnv)):
    trainer, state, step = load_run(run_dir, env_cls=env_cls)
    wb, _ = jax.jit(trainer.evaluate, static_argnums=(2, 3, 4))(state, jax.random.PRNGKey(seed), episodes, False, False)
    s = summarize(jax.device_get(wb), trainer.env.enclosed_width)
    row["step"] = int(step)
    row |= {f"{k}_{name}": s[k] for k in ("episode_return", "reached_rate", "grasped_rate", "lifted_rate",
                                          "success_rate")}
  return row


def train_row(overrides: list[str], episodes: int, seed: int) -> dict:
  """Train and evaluate one run under emulate_tf32 (see --train); its evaluation summary as a row."""
  from hrl_mjx import evaluate, train

  train.prevalidate(overrides)  # one line and exit code 2 for a bad override, before anything is compiled
  cfg = train.compose(overrides)
  if cfg.resume:  # as the CLI does: the saved run's config, total_steps from the command line if given
    cfg = train.resolve_resume(cfg, overrides)
  start = time.perf_counter()
  with emulate_tf32():
    run_dir, _ = train.run(cfg)
    wall = time.perf_counter() - start
    s = evaluate.evaluate(run_dir, episodes, seed)
  return {"train": " ".join(overrides), "run_dir": os.path.abspath(run_dir), "wall_s": wall,
          **{k: s[k] for k in ("step", "episodes", "episode_return", "reached_rate", "grasped_rate", "lifted_rate",
                               "success_rate", "alpha_start", "alpha_end")}}


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", type=int, default=32, help="envs of the divergence and scripted-grasp rollouts")
  p.add_argument("--runs", nargs="*", default=[], metavar="RUN_DIR", help="trained runs to play under each physics")
  p.add_argument("--train", nargs="+", metavar="OVERRIDE",
                 help="train hrl_mjx.train with these overrides (run_dir=... among them) under emulated TF32 instead")
  p.add_argument("--episodes", type=int, default=256, help="evaluation episodes per run and physics")
  p.add_argument("--seed", type=int, default=12345, help="evaluation seed (as hrl_mjx.evaluate's)")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/tf32_probe_<platform>.json)")
  args = p.parse_args(argv)
  if args.train and args.runs:
    sys.exit("error: --train and --runs: pass one of them (--train plays its own run)")
  for key in ("envs", "episodes"):
    if getattr(args, key) < 1:
      sys.exit(f"error: --{key} {getattr(args, key)}: allowed are integers >= 1")
  if jax.default_backend() != "cpu":
    sys.exit("error: this script emulates TF32 against a CPU's float32: run it with JAX_PLATFORMS=cpu")
  from hrl_mjx.evaluate import check_run
  from hrl_mjx.train import UsageError

  try:
    for run_dir in args.runs:  # before any compilation
      check_run(run_dir)
  except UsageError as e:
    sys.exit(f"error: {e}")

  if args.train:
    row = train_row(args.train, args.episodes, args.seed)
    table = [{"trained under TF32": row["train"], "wall s": f"{row['wall_s']:.0f}",
              **{k: f"{row[f'{k}_rate']:.1%}" for k in ("reached", "grasped", "lifted", "success")},
              "alpha start / end": f"{row['alpha_start']:.2f} / {row['alpha_end']:.2f}"}]
    return report("tf32_train", [row], args.out, table=table)

  from hrl_mjx.tasks.grasp import GraspConfig

  rows = physics_rows(GraspConfig(), args.envs)
  rows += [policy_row(r, args.episodes, args.seed) for r in args.runs]
  table = []
  for r in rows:
    if "policy" in r:
      table.append({"what": f"{r['policy']} actions, {r['envs']} envs",
                    **{f"max dqpos @{t}": f"{r[f'max_dqpos_{t}']:.2e}" for t in CHECKPOINTS},
                    "success f32 / tf32": f"{r['success_f32']:.0%} / {r['success_tf32']:.0%}"})
    else:
      table.append({"what": f"{os.path.basename(os.path.dirname(r['run_dir']))}/{os.path.basename(r['run_dir'])}"
                            f" @{r['step']:,}, {r['episodes']} episodes",
                    **{f"{k} f32 / tf32": f"{r[f'{k}_rate_f32']:.1%} / {r[f'{k}_rate_tf32']:.1%}"
                       for k in ("reached", "grasped", "lifted", "success")}})
  return report("tf32_probe", rows, args.out, table=table)  # the physics and the policy rows have their own columns


if __name__ == "__main__":
  main()
