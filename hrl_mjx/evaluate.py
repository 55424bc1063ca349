"""`python -m hrl_mjx.evaluate run_dir=RUN_DIR episodes=N`: deterministic episodes from a checkpoint.

Prints reach, grasp and lift success rates and writes RUN_DIR/eval/alpha_trace.csv
(episode,t,alpha: one row per env step), RUN_DIR/eval/alpha_mean.csv (t,alpha_mean,alpha_sd: over all the
episodes, one row per step) and RUN_DIR/eval/summary.json; a run that weighs its task's sub-tasks also gets
weights_mean.csv (t, then each sub-task's weight_<name>_mean and _sd over the episodes at each step). `sample=true` draws the
actions from the policies instead of taking their means (as training does); `checkpoint=best` evaluates
the best checkpoint. Each kind has its own folder: eval/, eval_sampled/, eval_best/, eval_best_sampled/.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from typing import Literal, Mapping, Optional

import hydra
from omegaconf import MISSING, DictConfig

from hrl_mjx import cli
from hrl_mjx.cli import (CONFIG_DIR, UsageError, check_mujoco_gl, check_types, fail, mute_other_threads,
                         register_keys)
from hrl_mjx.runs import check_checkpoint, check_out_dir, check_run, load_run, run_configs

MAX_EPISODES = 65536  # the most episodes of one evaluation, which runs them all at once on one device


@dataclasses.dataclass(frozen=True)
class EvalKeys:
  """The keys of `python -m hrl_mjx.evaluate` and their defaults (Hydra's config evaluate_keys); `check_args`
  judges them."""

  run_dir: str = MISSING  # a training run folder (holds config.yaml and checkpoints/)
  # Episodes, all run in parallel from fresh random object positions: deterministic unless sample=true.
  episodes: int = 16
  seed: int = 12345  # PRNG seed of the resets (and, with sample=true, of the actions); apart from training seeds
  checkpoint: Literal["latest", "best"] = "latest"  # best writes RUN_DIR/eval_best/
  # true: the actions drawn from the policies as in training, not their means (writes RUN_DIR/eval_sampled/, or
  # eval_best_sampled/).
  sample: bool = False
  # The share of episodes starting near the object: 0 the paper's home starts (whatever the run trained on), null as
  # in training.
  near_start: Optional[float] = 0.0


register_keys("evaluate_keys", EvalKeys)


def check_args(values: Mapping) -> EvalKeys:
  """The evaluation's keys from `values` (EvalKeys' fields; those left out keep their defaults), every one checked
  before anything is built: UsageError naming the first bad key, its value and what is allowed. Reads the run's
  config.yaml and its checkpoint (read-only); compiles and writes nothing."""
  known = [f.name for f in dataclasses.fields(EvalKeys)]
  unknown = sorted(str(k) for k in set(values) - set(known))
  if unknown:
    raise UsageError(f"unknown key {unknown[0]!r}: allowed keys are {', '.join(sorted(known))}")
  keys = EvalKeys(**values)
  if keys.run_dir == MISSING:
    raise UsageError("run_dir is missing: pass run_dir=RUN_DIR, a training run folder")
  check_types(keys)
  if not 1 <= keys.episodes <= MAX_EPISODES:
    raise UsageError(f"episodes={keys.episodes!r} is invalid: must be an integer in [1, {MAX_EPISODES}]")
  if not 0 <= keys.seed < 2**63:
    raise UsageError(f"seed={keys.seed!r} is invalid: must be an integer in [0, 2**63 - 1]")
  if keys.near_start is not None and not 0 <= keys.near_start <= 1:
    raise UsageError(f"near_start={keys.near_start!r} is invalid: must be a number in [0, 1] or null (as in training)")
  check_mujoco_gl()
  check_run(keys.run_dir, keys.checkpoint)
  run_configs(keys.run_dir, keys.checkpoint, keys.near_start)
  check_out_dir("run_dir", os.path.join(keys.run_dir, eval_folder(keys.checkpoint, keys.sample)))
  check_checkpoint(keys.run_dir, keys.checkpoint)
  return keys


def enclosed_steps(info: dict, enclosed_width: float):
  """[T, episodes] bool: the steps with the box between the pads (see summarize's enclosed_rate)."""
  import numpy as np

  return (np.asarray(info["grasped"]) > 0) & (np.asarray(info["finger_dist"]) >= enclosed_width)


def summarize(wb, enclosed_width: float) -> dict:
  """Success rates, return and alpha of a batch of evaluation episodes (a host WorkerBatch [T, episodes]).

  enclosed_rate: the share of episodes with a step where both pads touch the box (`grasped`) with the
  fingertips at least `enclosed_width` apart (GraspEnv.enclosed_width: 2.5 cm for the 4 cm box, whose
  claw shuts at 1 cm), i.e. the box between the pads. `grasped` alone also counts a shut claw whose two
  pads rest on one face of the box.
  """
  import numpy as np

  from hrl_mjx.rollout import EPISODE_FLAGS

  alpha = np.asarray(wb.alpha)  # [T, episodes]
  flags = np.asarray(wb.info["ep_flags"])[-1]  # ever reached / grasped / lifted
  enclosed = enclosed_steps(wb.info, enclosed_width)
  return {
      "episodes": int(alpha.shape[1]), "episode_length": int(alpha.shape[0]),
      "episode_return": float(np.mean(wb.info["ep_task_return"][-1])),
      "success_rate": float(np.mean(wb.info["success"][-1])),
      **{f"{k}_rate": float(np.mean(flags[:, i])) for i, k in enumerate(EPISODE_FLAGS)},
      "enclosed_rate": float(np.mean(enclosed.any(0))),
      "alpha_start": float(alpha[0].mean()), "alpha_end": float(alpha[-1].mean()),
      "final_hand_object_dist": float(np.mean(wb.info["hand_object_dist"][-1])),
      "final_finger_dist": float(np.mean(wb.info["finger_dist"][-1])),
  }


def eval_folder(checkpoint: str = "latest", sample: bool = False) -> str:
  """The folder of RUN_DIR an evaluation writes: eval, eval_sampled, eval_best or eval_best_sampled."""
  return "eval" + ("_best" if checkpoint == "best" else "") + ("_sampled" if sample else "")


def weight_summary(weights, names) -> dict:
  """Each sub-task's weight at the episodes' first and last steps, by name, from weights [T, episodes, K]."""
  return {"weights_start": {n: float(weights[0, :, i].mean()) for i, n in enumerate(names)},
          "weights_end": {n: float(weights[-1, :, i].mean()) for i, n in enumerate(names)}}


def write_eval(run_dir: str, summary: dict, alpha, folder: str = "eval", weights=None, names=None) -> None:
  """RUN_DIR/<folder>/summary.json, alpha_trace.csv (episode,t,alpha) and alpha_mean.csv (t,alpha_mean,alpha_sd:
  mean and sd over the episodes at each step) from alpha [T, episodes]; with weights [T, episodes, K] and the
  sub-tasks' names, weights_mean.csv (t, weight_<name>_mean, weight_<name>_sd for each)."""
  import numpy as np

  out = os.path.join(run_dir, folder)
  os.makedirs(out, exist_ok=True)
  if weights is not None and names:
    columns = [np.arange(weights.shape[0])]
    for i in range(len(names)):
      columns += [weights[..., i].mean(1), weights[..., i].std(1)]
    header = ",".join(["t"] + [f"weight_{n}_{stat}" for n in names for stat in ("mean", "sd")])
    np.savetxt(os.path.join(out, "weights_mean.csv"), np.stack(columns, 1), fmt=["%d"] + ["%.6f"] * (2 * len(names)),
               delimiter=",", header=header, comments="")
  steps, episodes = alpha.shape
  ep, t = np.meshgrid(np.arange(episodes), np.arange(steps), indexing="ij")
  np.savetxt(os.path.join(out, "alpha_trace.csv"), np.stack([ep.ravel(), t.ravel(), alpha.T.ravel()], 1),
             fmt=["%d", "%d", "%.6f"], delimiter=",", header="episode,t,alpha", comments="")
  np.savetxt(os.path.join(out, "alpha_mean.csv"), np.stack([np.arange(steps), alpha.mean(1), alpha.std(1)], 1),
             fmt=["%d", "%.6f", "%.6f"], delimiter=",", header="t,alpha_mean,alpha_sd", comments="")
  with open(os.path.join(out, "summary.json"), "w") as f:
    json.dump(summary, f, indent=1)


def evaluate(run_dir: str, episodes: int = 16, seed: int = 12345, checkpoint: str = "latest",
             near_start: float | None = 0.0, sample: bool = False) -> dict:
  """Run `episodes` deterministic episodes of the run's policy; returns (and writes) the summary.
  near_start: see load_run (default: every episode from the paper's home start).
  sample=True draws the actions from the policies instead (as in training). Writes RUN_DIR/<eval_folder>/."""
  check_args({"run_dir": run_dir, "episodes": episodes, "seed": seed, "checkpoint": checkpoint,
              "near_start": near_start, "sample": sample})

  import jax
  import jax.numpy as jnp
  import numpy as np

  from hrl_mjx.rollout import blended_subtasks

  trainer, state, step = load_run(run_dir, checkpoint, near_start)
  run = jax.jit(trainer.evaluate, static_argnums=(2, 3))  # sample traced: one program for both kinds
  wb, _ = run(state, jax.random.PRNGKey(seed), episodes, False, jnp.asarray(sample))
  summary = {"run_dir": os.path.abspath(run_dir), "checkpoint": checkpoint, "step": int(step),
             "near_start": trainer.env.config.near_start, "held_start": trainer.env.config.held_start,
             "sampled": sample}
  summary |= summarize(jax.device_get(wb), trainer.env.enclosed_width)
  names = blended_subtasks(trainer.env, trainer.cfg)
  weights = np.asarray(wb.weights)
  if names:
    summary |= weight_summary(weights, names)
  write_eval(run_dir, summary, np.asarray(wb.alpha), eval_folder(checkpoint, sample), weights, names)
  return summary


def prevalidate(argv: list[str]) -> None:
  """Check the whole command line (each job of a multirun) before Hydra starts (cli.prevalidate)."""
  cli.prevalidate(argv, "evaluate", check_args)


@hydra.main(config_path=CONFIG_DIR, config_name="evaluate", version_base=None)
def main(cfg: DictConfig) -> None:
  from hrl_mjx.checkpoint import CheckpointError

  try:
    s = evaluate(cfg.run_dir, cfg.episodes, cfg.seed, cfg.checkpoint, cfg.near_start, cfg.sample)
  except (UsageError, CheckpointError) as e:  # CheckpointError: a checkpoint of another config than config.yaml's
    fail(e, 2)
  kind = "sampled" if s["sampled"] else "deterministic"
  print(f"{s['episodes']} {kind} episodes of {s['run_dir']} (step {s['step']}):")
  print(f"  reached {s['reached_rate']:.1%}  grasped {s['grasped_rate']:.1%}  lifted {s['lifted_rate']:.1%}"
        f"  success (held at the end) {s['success_rate']:.1%}")
  if len(s.get("weights_start", {})) > 2:
    start, end = (" ".join(f"{n} {v:.2f}" for n, v in s[k].items()) for k in ("weights_start", "weights_end"))
    print(f"  episode return {s['episode_return']:.2f}  weights at the start: {start}; at the end: {end}")
  else:
    print(f"  episode return {s['episode_return']:.2f}  alpha start {s['alpha_start']:.2f} end {s['alpha_end']:.2f}")
  print(f"wrote alpha_trace.csv, alpha_mean.csv and summary.json in {os.path.join(s['run_dir'], eval_folder(s['checkpoint'], s['sampled']))}")


if __name__ == "__main__":
  mute_other_threads()
  prevalidate(sys.argv[1:])
  main()
