"""benchmarks/claw_probe.py: a trained policy with its claw forced shut (and its arm held)."""

import json
import os
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import claw_probe  # noqa: E402
from cli_utils import slow  # noqa: E402


@slow
def test_probe_closes_the_claw_and_holds_the_arm(trained, tmp_path):
  """A radius wider than the workspace turns the override on at the first step: the claw ends shut on
  nothing (the fingertip sites 1 cm apart), and holding the arm changes where the hand goes."""
  out = tmp_path / "probe.json"
  assert claw_probe.main([trained, "--episodes", "2", "--radius", "10", "--variants", "close,close_hold",
                          "--out", str(out)]) == 0
  rows = {r["variant"]: r for r in json.load(open(out))["rows"]}
  assert set(rows) == {"close", "close_hold"} and all(r["radius"] == 10 for r in rows.values())
  for r in rows.values():
    assert r["final_claw_cm"] < 1.5 and r["grasped"] == 0.0
  assert rows["close"]["reacher_return"] != rows["close_hold"]["reacher_return"]


@pytest.mark.parametrize("argv, message", [(["--variants", "close,open"], "--variants='open' is invalid"),
                                           (["--episodes", "0"], "--episodes=0 is invalid"),
                                           (["--radius", "-1"], "--radius=-1.0 is invalid"),
                                           (["--env", "finger_damping=-1"], "--env: env.finger_damping=-1 is invalid"),
                                           (["--env", "action_mode=cartesian"], "--env 'action_mode=cartesian' is invalid"),
                                           (["--env", "finger_damping"], "--env 'finger_damping' is invalid")])
def test_probe_refuses_bad_arguments_before_loading(trained, tmp_path, capsys, argv, message):
  with pytest.raises(SystemExit) as e:
    claw_probe.main([trained, "--out", str(tmp_path / "x.json"), *argv])
  assert e.value.code == 2 and message in capsys.readouterr().err
  assert not (tmp_path / "x.json").exists()


def test_probe_refuses_a_folder_without_a_run(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    claw_probe.main([str(tmp_path), "--out", str(tmp_path / "x.json")])
  assert e.value.code == 2 and "run_dir=" in capsys.readouterr().err


def test_probe_env_override_changes_the_scene_and_keeps_the_policy(trained):
  """--env's overrides reach the loaded env's model (the claw's slide joints, damping 1 -> 20); the run's
  own config and its restored parameters are those it trained with."""
  from hrl_mjx.evaluate import load_run

  (plain, p_state, _), (damped, d_state, _) = load_run(trained), load_run(trained, env_overrides=claw_probe.parse_env(["finger_damping=20"]))
  assert (plain.env.config.finger_damping, damped.env.config.finger_damping) == (1.0, 20.0)
  assert np.asarray(damped.env.mjx_model.dof_damping).max() == 20.0 > np.asarray(plain.env.mjx_model.dof_damping).max()
  for a, b in zip(*(jax.tree.leaves(s.worker_params) for s in (p_state, d_state))):
    np.testing.assert_array_equal(a, b)


def test_probe_checks_env_overrides_against_each_runs_own_config(trained, tmp_path, capsys):
  """sim_dt=0.02 fits the default ctrl_dt (0.02 s) but not a run trained at ctrl_dt=0.01: that run is refused
  with one line before the first run (a default one, listed first) is played, and no JSON is written."""
  from omegaconf import OmegaConf

  fast = tmp_path / "fast"
  os.makedirs(fast / "checkpoints" / "latest")
  cfg = OmegaConf.load(os.path.join(trained, "config.yaml"))
  cfg.env.ctrl_dt = 0.01
  OmegaConf.save(cfg, fast / "config.yaml")
  assert claw_probe.parse_env(["sim_dt=0.02"]) == {"sim_dt": 0.02}  # fine against the defaults
  with pytest.raises(SystemExit) as e:
    claw_probe.main([trained, str(fast), "--env", "sim_dt=0.02", "--out", str(tmp_path / "x.json")])
  err = capsys.readouterr().err
  assert e.value.code == 2 and "env.sim_dt=0.02" in err and "ctrl_dt=0.01" in err and "Traceback" not in err
  assert not (tmp_path / "x.json").exists()


@slow
def test_lift_override_raises_a_held_box_that_the_plain_env_leaves_down():
  """close_lift's env: from a held start (the box enclosed on the first step) the override sends the hand
  straight up, so the box rises with it; the plain env, given the same no-move actions, leaves it where it
  started or lower (it slips down the pads by about 1.5 cm). A trigger on the wrong step or a move on the
  wrong axis would break one of the two."""
  from hrl_mjx.tasks.grasp import GraspEnv
  from hrl_mjx.tasks.grasp.env import GraspConfig

  cfg = GraspConfig(action_mode="cartesian", held_start=1.0, held_height=0.02, episode_length=20)
  action = jax.numpy.array([0.0, 0.0, 0.0, -1.0])  # no move, claw shut
  heights = {}
  for name, env in (("plain", GraspEnv(cfg)), ("lift", claw_probe.variant_env("close_lift", 0.02)(cfg))):
    step = jax.jit(env.step)
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    h0 = float(s.metrics["object_height"])
    for _ in range(8):
      s = step(s, action)
    heights[name] = (h0, float(s.metrics["object_height"]), float(s.metrics["grasped"]))
    if name == "lift":
      assert float(s.info["probe_on"]) == 1.0
  (p0, p1, _), (l0, l1, l_grasped) = heights["plain"], heights["lift"]
  assert p0 == l0 and p1 < p0 + 0.005, heights  # same start; no higher without the override
  assert l1 - l0 > 0.03 and l_grasped == 1.0, heights  # 8 steps of up to 1 cm (5.8 cm measured): lifted, still held


def test_lift_variants_are_refused_for_a_joint_mode_run(trained, tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    claw_probe.main([trained, "--variants", "learned,lift", "--out", str(tmp_path / "x.json")])
  err = capsys.readouterr().err
  assert e.value.code == 2 and "--variants='lift' is invalid" in err and "action_mode='joint'" in err
  assert not (tmp_path / "x.json").exists()
