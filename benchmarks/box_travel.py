"""Where a run's policy leaves the box: its travel over the deterministic evaluation episodes.

    python benchmarks/box_travel.py RUN_DIR [RUN_DIR ...] --episodes 256

The episodes are hrl_mjx.evaluate's (the same seed, from home), played with their physics recorded as
`hrl_mjx.render` does (render.trajectory). Per run: the box's horizontal travel from the state after the
first step to the last one (mean, median, max, in cm), the share of episodes in which it moved more than
--moved cm, its mean radial move from the arm's base (positive: pushed away from the base), and the share of
episodes that end with it tipped more than --tipped degrees from upright. Question behind it (issue 4): the
paper's experiment 2 reaches and "the gripper policy tries to take over"; does a shut claw push the box?
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import report  # noqa: E402


def box_motion(qpos: np.ndarray, qadr: int, base_xy) -> dict:
  """From qpos [T, E, nq] with the box's free joint at qadr (position, then quaternion w, x, y, z): per
  episode its horizontal travel (m), its radial move from base_xy (m, + away from it) and its final tilt
  (degrees between its z axis and the world's)."""
  start, end = qpos[0, :, qadr:qadr + 2], qpos[-1, :, qadr:qadr + 2]
  base = np.asarray(base_xy, np.float64)
  _, x, y, _ = np.moveaxis(qpos[-1, :, qadr + 3:qadr + 7].astype(np.float64), -1, 0)
  up = np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)  # the z component of the box's z axis
  return {"travel": np.linalg.norm(end - start, axis=-1),
          "radial": np.linalg.norm(end - base, axis=-1) - np.linalg.norm(start - base, axis=-1),
          "tilt": np.degrees(np.arccos(up))}


def measure(run_dir: str, episodes: int, moved_cm: float, tipped_deg: float) -> dict:
  from hrl_mjx.render import trajectory

  env, qpos, _, _, step = trajectory(run_dir, episodes)
  m = env.mj_model
  motion = box_motion(qpos, int(m.jnt_qposadr[m.joint("object").id]), m.body("base").pos[:2])
  cm = {k: 100.0 * v for k, v in motion.items() if k != "tilt"}
  return {"run": run_dir, "step": step, "episodes": episodes,
          "travel_cm_mean": float(cm["travel"].mean()), "travel_cm_median": float(np.median(cm["travel"])),
          "travel_cm_max": float(cm["travel"].max()), "moved_share": float((cm["travel"] > moved_cm).mean()),
          "radial_cm_mean": float(cm["radial"].mean()), "tipped_share": float((motion["tilt"] > tipped_deg).mean())}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("runs", nargs="+", help="run folders (config.yaml and checkpoints/latest)")
  p.add_argument("--episodes", type=int, default=256)
  p.add_argument("--moved", type=float, default=2.0, help="cm of travel that count as moved")
  p.add_argument("--tipped", type=float, default=20.0, help="degrees from upright that count as tipped")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/box_travel_<platform>.json)")
  a = p.parse_args(argv)
  for key, value in (("--episodes", a.episodes), ("--moved", a.moved), ("--tipped", a.tipped)):
    if value <= 0:
      p.error(f"{key}={value} is invalid: must be > 0")
  from hrl_mjx.evaluate import check_run
  from hrl_mjx.train import UsageError, enable_compilation_cache

  for run in a.runs:  # every folder checked before the first one compiles
    try:
      check_run(run, "latest")
    except UsageError as e:
      p.error(str(e))
  enable_compilation_cache()
  rows = [measure(run, a.episodes, a.moved, a.tipped) for run in a.runs]
  table = [{k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()} for r in rows]
  report("box_travel", rows, a.out, table=table, moved_cm=a.moved, tipped_deg=a.tipped)
  return 0


if __name__ == "__main__":
  sys.exit(main())
