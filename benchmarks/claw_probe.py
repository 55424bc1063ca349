"""Would closing the claw have paid? A trained policy's deterministic episodes, as learned and with its
claw command overridden to "closed" from the first step the hand is within --radius of the object.

    python benchmarks/claw_probe.py RUN_DIR [RUN_DIR ...] --episodes 128
    python benchmarks/claw_probe.py RUN_DIR --env finger_damping=20   # the same policy, a slower claw
    python benchmarks/claw_probe.py RUN_DIR --variants learned,lift,close_lift   # would its grip lift?

The question behind it (issue 4): the paper's reacher arrives and never grips, and so do our runs whose
manager sends alpha to 0, though alpha = 0 pays eq. 16's gripper reward only, whose c3 d(FT1, FT2) term
asks for a closed claw. The variants of each run play the same episodes (same key):

- learned: the policy as trained (evaluate's episodes);
- close: the claw forced shut from the first step within --radius (sticky), the arm still the policy's;
- close_hold: the same, and the arm's command frozen at its value on that step (joint targets held;
  in cartesian mode no further hand moves).
- lift, close_lift (issue 6, cartesian runs only): from the first step the box is enclosed between the
  pads, the hand goes straight up at full speed, with the policy's own claw command (lift) or the claw
  forced shut (close_lift). A run that grips and never lifts: if `lift` lifts, its grip would hold and
  only the upward move is missing; if only `close_lift` does, its claw command squeezes too weakly.

Columns: reach / grasp / enclosed (grasped with the box between the pads, see evaluate.summarize) /
lift rates (ever in the episode), held-at-the-end success, the task return,
the eq. 15 and eq. 16 rewards summed over the episode, the blended reward with the manager's alpha, the
share of steps inside eq. 16's eps bonus radius, the final claw width and the final hand-box distance (a
thrown box ends far from the hand), and the policy's mean claw command and z move over the steps
with the box enclosed. `--env KEY=VALUE` (repeatable) plays the run in a changed scene, of
the physics settings in ENV_KEYS, which leave the observation and action sizes alone. A variant whose eq. 16
return is lower than the learned one's says that, from where the policy puts the hand, closing does not
pay under the paper's gripper reward.
"""

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from omegaconf import OmegaConf

sys.path.insert(0, os.path.dirname(__file__))
from common import report  # noqa: E402

from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402
from hrl_mjx.tasks.grasp.env import GraspConfig  # noqa: E402
from hrl_mjx.evaluate import enclosed_steps, load_run, run_configs, summarize  # noqa: E402
from hrl_mjx.train import UsageError  # noqa: E402

VARIANTS = ("learned", "close", "close_hold", "lift", "close_lift")
LIFT_VARIANTS = ("lift", "close_lift")  # cartesian runs only
ENV_KEYS = ("finger_damping", "solver", "solver_iterations", "ls_iterations", "sim_dt")


def claw_override(hold_arm: bool, radius: float, lift: bool = False, close: bool = True):
  """A GraspEnv subclass whose actions are overridden from a trigger step on (sticky).

  lift=False: the trigger is the first step the hand is within `radius` of the object; then the claw
  closes and, with hold_arm, the arm stops. lift=True (cartesian runs only): the trigger is the first
  step the box is enclosed (both pads touch it with the fingertips at least env.enclosed_width apart);
  then the hand goes straight up at full speed (move (0, 0, +1)), the claw shut (close) or the policy's.
  """

  class ClawOverride(GraspEnv):

    def reset(self, rng):
      s = super().reset(rng)
      return s.replace(info=s.info | {"probe_on": jnp.zeros(()), "probe_action": jnp.zeros(self.action_size)})

    def step(self, state, action):
      on_before = state.info["probe_on"] > 0
      if lift:
        m = state.metrics
        on = on_before | ((m["grasped"] > 0) & (m["finger_dist"] >= self.enclosed_width))
        forced = action.at[:-1].set(jnp.array([0.0, 0.0, 1.0]))
        held = state.info["probe_action"]
      else:
        on = on_before | (state.metrics["hand_object_dist"] < radius)
        held = jnp.where(on & ~on_before, action, state.info["probe_action"])  # the action of the first step on
        if self._cartesian:
          held = held.at[:-1].set(0.0)  # a cartesian action moves the hand target: no move holds it
        forced = held if hold_arm else action
      if close:
        forced = forced.at[-1].set(-1.0)  # -1: the claw's closed end
      s = super().step(state, jnp.where(on, forced, action))
      return s.replace(info=s.info | {"probe_on": on.astype(jnp.float32), "probe_action": held})

  return ClawOverride


def variant_env(variant: str, radius: float):
  """The env class that plays `variant` (None: the learned policy in the plain GraspEnv)."""
  return {"learned": lambda: None,
          "close": lambda: claw_override(False, radius),
          "close_hold": lambda: claw_override(True, radius),
          "lift": lambda: claw_override(False, radius, lift=True, close=False),
          "close_lift": lambda: claw_override(False, radius, lift=True)}[variant]()


def parse_env(items: list[str]) -> dict:
  """{key: value} from KEY=VALUE strings (values read as YAML); ValueError naming a bad one."""
  out = {}
  for item in items:
    key, sep, value = item.partition("=")
    if not sep or key not in ENV_KEYS:
      raise ValueError(f"--env {item!r} is invalid: must be KEY=VALUE with KEY one of {', '.join(ENV_KEYS)}")
    out[key] = yaml.safe_load(value)
  try:
    GraspConfig(**out)  # GraspConfig's own checks, before anything is compiled
  except (TypeError, ValueError) as e:
    raise ValueError(f"--env: {e}") from None
  return out


def probe(run_dir: str, variant: str, episodes: int, radius: float, seed: int = 12345, env: dict | None = None) -> dict:
  """evaluate.summarize's figures of one variant, plus the sub-task returns and the eps-radius share."""
  trainer, state, _ = load_run(run_dir, env_cls=variant_env(variant, radius), env_overrides=env)
  wb, _ = jax.jit(trainer.evaluate, static_argnums=(2, 3, 4))(state, jax.random.PRNGKey(seed), episodes, False, False)
  wb = jax.device_get(wb)
  s = summarize(wb, trainer.env.enclosed_width)
  sub = np.stack([np.asarray(wb.info["subtask_rewards"][k]) for k in trainer.env.subtask_names], -1)  # [T, E, 2]
  alpha = np.asarray(wb.alpha)  # [T, E]
  eps = trainer.env.config.reach_eps
  return {"run": run_dir, "variant": variant, "reached": s["reached_rate"], "grasped": s["grasped_rate"],
          "enclosed": s["enclosed_rate"], "lifted": s["lifted_rate"], "success": s["success_rate"], "task_return": s["episode_return"],
          "reacher_return": float(sub[..., 0].sum(0).mean()), "gripper_return": float(sub[..., 1].sum(0).mean()),
          "blended_return": float((alpha * sub[..., 0] + (1 - alpha) * sub[..., 1]).sum(0).mean()),
          "within_eps": float(np.mean(np.asarray(wb.info["hand_object_dist"]) < eps)),
          "final_claw_cm": 100 * s["final_finger_dist"], "final_hand_box_cm": 100 * s["final_hand_object_dist"],
          "alpha_mean": float(alpha.mean()), **enclosed_actions(wb, trainer.env.enclosed_width)}


def enclosed_actions(wb, enclosed_width: float) -> dict:
  """The policy's own mean claw command (-1 shut, +1 open) and, for a cartesian run, its mean z move (+1 up
  at full speed) over the steps where the box is enclosed; NaN when no step is. Overridden variants report
  what the policy asked for, not what the override did."""
  enclosed = enclosed_steps(wb.info, enclosed_width)
  act = np.clip(np.asarray(wb.action), -1.0, 1.0)[enclosed]  # [steps, action_size]
  out = {"enclosed_steps": float(enclosed.mean()), "enclosed_claw_cmd": float(act[:, -1].mean()) if len(act) else float("nan")}
  if act.shape[-1] == 4:  # cartesian: x, y, z move + claw
    out["enclosed_z_move"] = float(act[:, 2].mean()) if len(act) else float("nan")
  return out


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("runs", nargs="+", help="run folders (config.yaml and checkpoints/latest)")
  p.add_argument("--episodes", type=int, default=128)
  p.add_argument("--radius", type=float, default=None, help="metres; default: the run's env.reach_eps")
  p.add_argument("--variants", default=None, help=f"comma-separated, of {', '.join(VARIANTS)} "
                 "(default: all, less the lift variants for a joint-mode run)")
  p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                 help=f"play in a changed scene (repeatable), KEY one of {', '.join(ENV_KEYS)}")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/claw_probe_<platform>.json)")
  a = p.parse_args(argv)
  variants = a.variants.split(",") if a.variants else list(VARIANTS)
  bad = [v for v in variants if v not in VARIANTS]
  if bad:
    p.error(f"--variants={bad[0]!r} is invalid: must be among {', '.join(VARIANTS)}")
  if a.episodes <= 0:
    p.error(f"--episodes={a.episodes} is invalid: must be > 0")
  if a.radius is not None and a.radius <= 0:
    p.error(f"--radius={a.radius} is invalid: must be > 0")
  try:
    env = parse_env(a.env)
  except ValueError as e:
    p.error(str(e))
  plays = {}  # run -> its variants
  for run in a.runs:  # every run, with the --env values on its own config, before the first one compiles
    try:
      _, env_cfg = run_configs(run, env_overrides=env)
    except UsageError as e:
      p.error(str(e))
    lifts = [v for v in variants if v in LIFT_VARIANTS]
    plays[run] = variants
    if lifts and env_cfg.action_mode != "cartesian":
      if a.variants:
        p.error(f"--variants={lifts[0]!r} is invalid for {run}: env.action_mode={env_cfg.action_mode!r}, "
                f"the lift variants need env.action_mode='cartesian'")
      plays[run] = [v for v in variants if v not in LIFT_VARIANTS]
  rows = []
  for run in a.runs:
    radius = a.radius
    if radius is None:
      radius = float(OmegaConf.load(os.path.join(run, "config.yaml")).env.reach_eps)
    rows += [probe(run, v, a.episodes, radius, env=env) | {"radius": radius} for v in plays[run]]
  table = [{"run": os.path.basename(os.path.normpath(r["run"])) if len(a.runs) == 1 else r["run"],
            **{k: round(v, 3) if isinstance(v, float) else v for k, v in r.items() if k != "run"}} for r in rows]
  report("claw_probe", rows, a.out, table=table, episodes=a.episodes, env=env)
  return 0


if __name__ == "__main__":
  sys.exit(main())
