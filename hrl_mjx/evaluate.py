"""`python -m hrl_mjx.evaluate run_dir=RUN_DIR episodes=N`: deterministic episodes from a checkpoint.

Prints reach, grasp and lift success rates and writes RUN_DIR/eval/alpha_trace.csv
(episode,t,alpha: one row per env step), RUN_DIR/eval/alpha_mean.csv (t,alpha_mean,alpha_sd: over all the
episodes, one row per step) and RUN_DIR/eval/summary.json; a run that weighs its task's sub-tasks also gets
weights_mean.csv (t, then each sub-task's weight_<name>_mean and _sd over the episodes at each step). `sample=true` draws the
actions from the policies instead of taking their means (as training does); `checkpoint=best` evaluates
the best checkpoint. Each kind has its own folder: eval/, eval_sampled/, eval_best/, eval_best_sampled/.
"""

from __future__ import annotations

import json
import os
import sys

import hydra
from omegaconf import DictConfig

from hrl_mjx.cli import CONFIG_DIR, UsageError
from hrl_mjx.config import is_int
from hrl_mjx.runs import check_run, load_run, run_configs  # noqa: F401 (run_configs: for the benchmarks)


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
  if not is_int(episodes) or episodes <= 0:
    raise UsageError(f"episodes={episodes!r} is invalid: must be an integer > 0")
  if not is_int(seed) or seed < 0:
    raise UsageError(f"seed={seed!r} is invalid: must be an integer >= 0")
  if not isinstance(sample, bool):
    raise UsageError(f"sample={sample!r} is invalid: must be true or false")
  check_run(run_dir, checkpoint)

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


@hydra.main(config_path=CONFIG_DIR, config_name="evaluate", version_base=None)
def main(cfg: DictConfig) -> None:
  try:
    s = evaluate(cfg.run_dir, cfg.episodes, cfg.seed, cfg.checkpoint, cfg.near_start, cfg.sample)
  except UsageError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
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
  main()
