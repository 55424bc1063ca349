"""The task seam: the registry, and a task of the user's own (examples/point_mass.py) trained from Python
and from the CLI without editing hrl_mjx."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from cli_utils import ROOT, read_csv
from hrl_mjx import tasks, trainer
from hrl_mjx.cli import UsageError, build_configs, compose

EXAMPLES = os.path.join(ROOT, "examples")
sys.path.insert(0, EXAMPLES)
# One small program for both the in-memory and the CLI run (the second finds it in the compilation cache).
POINT = {"tau": 5, "envs": 16, "windows_per_iter": 2, "num_minibatches": 2, "total_steps": 16 * 10 * 4,
         "worker_hidden": (32, 32), "manager_hidden": (8,), "lr": 3e-3}
POINT_CLI = ["tau=5", "envs=16", "algo.windows_per_iter=2", "algo.num_minibatches=2", f"total_steps={16 * 10 * 4}",
             "algo.worker_hidden=[32,32]", "algo.manager_hidden=[8]", "lr=3e-3", "env.episode_length=20"]


def test_the_registry_names_and_loads_the_grasp_task():
  assert "grasp" in tasks.names()
  env = tasks.load("grasp", action_mode="cartesian", episode_length=100)
  assert env.config.action_mode == "cartesian" and env.episode_length == 100 and env.action_size == 4
  assert env.subtask_names == ("reacher", "gripper")
  assert tasks.get("grasp").scene.endswith("arm_claw.xml") and os.path.isfile(tasks.get("grasp").scene)


def test_bad_task_names_and_keys_are_one_line_errors():
  with pytest.raises(tasks.TaskError, match="task='nope' is invalid: must be one of grasp"):
    tasks.get("nope")
  with pytest.raises(tasks.TaskError, match="cannot import 'no_such_module'"):
    tasks.get("no_such_module:Env")
  with pytest.raises(tasks.TaskError, match="unknown key 'env.colour' of task 'grasp': allowed are"):
    tasks.load("grasp", colour="red")
  with pytest.raises(UsageError, match="task='nope' is invalid"):
    compose(["task=nope"])


def test_register_refuses_a_config_that_is_not_a_dataclass():
  with pytest.raises(tasks.TaskError, match="default_config must be a dataclass instance"):
    tasks.register("broken", lambda c: None, {"episode_length": 10})
  assert "broken" not in tasks.names()


def test_a_user_task_composes_from_its_module_path():
  train_cfg, env_cfg = build_configs(compose(["task=point_mass:PointMassEnv", "env.episode_length=20"]))
  assert type(env_cfg).__name__ == "PointMassConfig" and env_cfg.episode_length == train_cfg.episode_length == 20
  with pytest.raises(UsageError, match="env.target_range=-1.0 is invalid"):  # the user's own check, before compiling
    build_configs(compose(["task=point_mass:PointMassEnv", "env.target_range=-1"]))


@pytest.fixture(scope="module")
def point_run():
  import point_mass  # registers "point_mass"

  env = tasks.load("point_mass", episode_length=20)
  assert isinstance(env, point_mass.PointMassEnv)
  steps = []
  make_policy, params, rows = trainer.train(env, POINT, lambda step, row: steps.append(step))
  return env, make_policy, params, rows, steps


def test_a_user_task_trains_in_memory_and_its_policy_acts(point_run):
  env, make_policy, params, rows, steps = point_run
  assert steps == [160, 320, 480, 640] and len(rows) == 4
  assert all(np.isfinite(r["worker_policy_loss"]) and np.isfinite(r["manager_value_loss"]) for r in rows)
  assert rows[0]["subtask_reach"] < 0 and rows[0]["subtask_settle"] <= 0  # its sub-tasks, by name
  policy = make_policy(params)
  state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 3))
  action, carry = policy(state.obs, jax.random.PRNGKey(0))
  assert action.shape == (3, 2) and carry.t.tolist() == [1, 1, 1]
  again, carry2 = policy(state.obs, jax.random.PRNGKey(5), carry)  # deterministic: the key does not matter
  np.testing.assert_array_equal(carry2.alpha, carry.alpha)  # within a window the manager's alpha holds
  np.testing.assert_array_equal(again, action)


def test_a_user_task_trains_from_the_cli_with_the_numbers_of_the_api(point_run, tmp_path):
  rows = point_run[3]
  run_dir = tmp_path / "run"
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.train", "task=point_mass:PointMassEnv", *POINT_CLI,
                         f"run_dir={run_dir}"], cwd=EXAMPLES, capture_output=True, text=True, timeout=600)
  assert proc.returncode == 0, proc.stderr[-3000:]
  assert "Failed to import warp" not in proc.stdout + proc.stderr
  assert "compiling the training iteration" in proc.stdout and f"tensorboard --logdir {run_dir}" in proc.stdout
  csv_rows = read_csv(run_dir / "metrics.csv")
  for key in ("episode_return", "worker_policy_loss", "manager_value_loss", "subtask_reach"):
    np.testing.assert_allclose([float(r[key]) for r in csv_rows], [r[key] for r in rows], rtol=1e-6, err_msg=key)
