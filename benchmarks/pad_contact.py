"""The pads' first contact: how far they sink into the box as the claw shuts round it, how fast the box
is knocked, and whether it is still lifted, for several `env.finger_damping` values and hand offsets.

    python benchmarks/pad_contact.py                              # MJX, as training steps it
    python benchmarks/pad_contact.py --engine mujoco              # MuJoCo's C engine, same schedule
    python benchmarks/pad_contact.py --damping 1 10 20 40 --offsets 0 1 2

Each case starts with the open claw round the resting box (the hand site at the box's centre, moved by
OFFSET cm along the pads' axis), holds 0.2 s, shuts the claw for 0.5 s, raises the hand 6 cm over 1 s
and holds 0.5 s (hand targets by `arm_ik`, as the scripted grasp). Columns:
- contact_ms: time from the close command until the fingertips are less than the box's width apart;
- sink_mm: per face, half of (box width - the least fingertip distance while shutting); the pad-box
  contact's time constant is MuJoCo's floor of two timesteps, so the closing speed sets it;
- box_vmax_cm_s: the box's peak speed over the whole case;
- lift_cm: the box's final height above rest (the hand rose 6 cm; the arm sags under the load).
"""

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

sys.path.insert(0, os.path.dirname(__file__))
from common import RESULTS_DIR, report  # noqa: E402

from hrl_mjx.tasks.grasp import GraspConfig, GraspEnv  # noqa: E402
from hrl_mjx.tasks.grasp.env import FINGER_OPEN, NUM_ARM_JOINTS, arm_ik  # noqa: E402

BOX_XY = (0.35, 0.0)  # the box's resting centre, metres from the arm base
SETTLE, CLOSE, LIFT, HOLD = 0.2, 0.5, 1.0, 0.5  # seconds
RISE = 0.06  # metres the hand target rises


def schedule(env: GraspEnv, offset: float) -> np.ndarray:
  """ctrl [steps, nu] of one case, one row per physics step."""
  dt = env.mj_model.opt.timestep
  t = np.arange(int(round((SETTLE + CLOSE + LIFT + HOLD) / dt))) * dt
  rise = RISE * np.clip((t - SETTLE - CLOSE) / LIFT, 0.0, 1.0)
  hand = np.stack([np.full_like(t, BOX_XY[0]), np.full_like(t, BOX_XY[1] + offset), env._obj_rest_z + rise], -1)
  claw = np.where(t < SETTLE, FINGER_OPEN, 0.0)
  return np.concatenate([np.asarray(arm_ik(jnp.asarray(hand))), np.stack([claw, claw], -1)], -1)


def first_qpos(env: GraspEnv, ctrl0: np.ndarray) -> np.ndarray:
  qpos = np.array(env.mj_model.qpos0)
  qpos[:NUM_ARM_JOINTS], qpos[NUM_ARM_JOINTS : NUM_ARM_JOINTS + 2] = ctrl0[:NUM_ARM_JOINTS], FINGER_OPEN
  qpos[env._obj_qadr : env._obj_qadr + 7] = [*BOX_XY, env._obj_rest_z, 1, 0, 0, 0]
  return qpos


def run_mujoco(env: GraspEnv, ctrl: np.ndarray):
  """(fingertip distance [steps], box speed [steps], box height [steps]) in MuJoCo's C engine."""
  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = first_qpos(env, ctrl[0])
  mujoco.mj_forward(m, d)
  out = np.zeros((len(ctrl), 3))
  v = env._obj_vadr
  for i, c in enumerate(ctrl):
    d.ctrl[:] = c
    mujoco.mj_step(m, d)
    out[i] = (np.linalg.norm(d.site_xpos[env._ft1] - d.site_xpos[env._ft2]), np.linalg.norm(d.qvel[v : v + 3]),
              d.qpos[env._obj_qadr + 2])
  return out.T


@jax.jit
def _run_mjx(model: mjx.Model, qpos: jax.Array, ctrl: jax.Array, sites: jax.Array, adr: jax.Array):
  data = mjx.forward(model, mjx.make_data(model).replace(qpos=qpos))

  def step(data, c):
    data = mjx.step(model, data.replace(ctrl=c))
    ft = jnp.linalg.norm(data.site_xpos[sites[0]] - data.site_xpos[sites[1]])
    vel = jax.lax.dynamic_slice_in_dim(data.qvel, adr[0], 3)
    return data, jnp.stack([ft, jnp.linalg.norm(vel), data.qpos[adr[1]]])

  return jax.lax.scan(step, data, ctrl)[1].T


def run_mjx(env: GraspEnv, ctrl: np.ndarray):
  """The same in MJX (the model is an argument of the jitted scan, not a constant in it)."""
  sites = jnp.array([env._ft1, env._ft2])
  adr = jnp.array([env._obj_vadr, env._obj_qadr + 2])
  return np.asarray(_run_mjx(env.mjx_model, jnp.asarray(first_qpos(env, ctrl[0])), jnp.asarray(ctrl), sites, adr))


def case(env: GraspEnv, offset: float, engine: str) -> dict:
  ctrl = schedule(env, offset)
  ft, speed, z = (run_mjx if engine == "mjx" else run_mujoco)(env, ctrl)
  dt = env.mj_model.opt.timestep
  settle, close = int(round(SETTLE / dt)), int(round((SETTLE + CLOSE) / dt))
  width = 2 * float(env.mj_model.geom("object").size[1])
  shut = np.flatnonzero(ft[settle:close] < width)
  return {"contact_ms": round(1000 * float(shut[0] + 1) * dt) if len(shut) else None,
          "sink_mm": round(1000 * (width - float(ft[settle:close].min())) / 2, 1),
          "box_vmax_cm_s": round(100 * float(speed.max()), 1), "lift_cm": round(100 * (float(z[-1]) - env._obj_rest_z), 2)}


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx")
  p.add_argument("--damping", type=float, nargs="+", default=[1.0, 5.0, 10.0, 20.0, 40.0],
                 help="env.finger_damping values (N s/m; the scene file's is 1)")
  p.add_argument("--offsets", type=float, nargs="+", default=[0.0, 1.0, 2.0], help="hand offsets, cm")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/pad_contact_<engine>_<platform>.json)")
  args = p.parse_args(argv)
  for damping in args.damping:  # GraspConfig's own check, before anything is compiled
    try:
      GraspConfig(finger_damping=damping)
    except ValueError as e:
      p.error(f"--damping: {e}")
  rows = []
  for damping in args.damping:
    env = GraspEnv(finger_damping=damping)
    for offset in args.offsets:
      rows.append({"engine": args.engine, "finger_damping": damping, "offset_cm": offset,
                   **case(env, offset / 100, args.engine)})
      print(rows[-1], flush=True)
  out = args.out or os.path.join(RESULTS_DIR, f"pad_contact_{args.engine}_{jax.devices()[0].platform}.json")
  report("pad_contact", rows, out)
  return rows


if __name__ == "__main__":
  main()
