"""benchmarks/box_travel.py: where a policy leaves the box."""

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import box_travel  # noqa: E402

EPISODES = 2  # as test_render's: the trained fixture's evaluation program with physics is shared


def test_box_motion_measures_travel_radial_move_and_tilt():
  """A box at (0.3, 0) moved to (0.33, 0.04) (5 cm, 2.1 cm further from the base at the origin) and turned a
  quarter about x; a second one that stays put, upright."""
  qadr, nq = 3, 10
  qpos = np.zeros((4, 2, nq), np.float32)
  qpos[:, :, qadr:qadr + 3] = [0.3, 0.0, 0.02]
  qpos[:, :, qadr + 3] = 1.0  # upright: w = 1
  qpos[-1, 0, qadr:qadr + 2] = [0.33, 0.04]
  qpos[-1, 0, qadr + 3:qadr + 7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
  m = box_travel.box_motion(qpos, qadr, (0.0, 0.0))
  np.testing.assert_allclose(m["travel"], [0.05, 0.0], atol=1e-6)
  np.testing.assert_allclose(m["radial"], [np.hypot(0.33, 0.04) - 0.3, 0.0], atol=1e-6)
  np.testing.assert_allclose(m["tilt"], [90.0, 0.0], atol=1e-3)
  np.testing.assert_allclose(box_travel.box_motion(qpos, qadr, (0.6, 0.0))["radial"][0],
                             np.hypot(0.27, 0.04) - 0.3, atol=1e-6)  # the base beyond the box: it moved closer


def test_box_travel_reads_the_runs_recorded_physics(trained, tmp_path):
  """The script's figures are those of render.trajectory's qpos for the same episodes; bad input is refused
  before anything compiles."""
  from hrl_mjx.render import trajectory

  out = tmp_path / "travel.json"
  assert box_travel.main([trained, "--episodes", str(EPISODES), "--out", str(out)]) == 0
  (row,) = json.load(open(out))["rows"]
  env, qpos, _, _, _ = trajectory(trained, EPISODES)
  box = qpos[:, :, env.mj_model.jnt_qposadr[env.mj_model.joint("object").id]:][..., :2]  # [T, E, xy]
  assert row["travel_cm_max"] == pytest.approx(100 * np.linalg.norm(box[-1] - box[0], axis=-1).max(), abs=1e-4)
  assert row["episodes"] == EPISODES and 0.0 <= row["moved_share"] <= 1.0
  with pytest.raises(SystemExit):
    box_travel.main([str(tmp_path / "missing"), "--out", str(tmp_path / "x.json")])
  with pytest.raises(SystemExit):
    box_travel.main([trained, "--episodes", "0", "--out", str(tmp_path / "x.json")])
  assert not (tmp_path / "x.json").exists()
