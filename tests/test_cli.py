"""The CLI end to end: train (and learn), what evaluate writes, multirun, bad input (resume: test_reliability)."""

import json
import os

import numpy as np
import pytest
from omegaconf import OmegaConf

from cli_utils import ITERS, STEPS_PER_ITER, TINY, cli, read_csv, train
from hrl_mjx.train import UsageError, build_configs, compose


def test_train_writes_a_run_folder(trained):
  assert OmegaConf.load(os.path.join(trained, "config.yaml")).tau == 10
  rows = read_csv(os.path.join(trained, "metrics.csv"))
  assert [int(r["iteration"]) for r in rows] == list(range(1, ITERS + 1))
  for key in ("env_steps", "episodes", "episode_return", "alpha_mean", "alpha_std", "success_rate", "sps",
              "worker_policy_loss", "worker_value_loss", "worker_approx_kl", "worker_entropy",
              "manager_policy_loss", "manager_value_loss", "manager_approx_kl", "manager_entropy"):
    assert key in rows[0], key
  assert int(rows[-1]["env_steps"]) == ITERS * STEPS_PER_ITER
  assert float(rows[-1]["episodes"]) == 32 * ITERS  # one 50-step episode per env per iteration
  assert any(f.startswith("events.out.tfevents") for f in os.listdir(os.path.join(trained, "tb")))
  assert os.listdir(os.path.join(trained, "checkpoints", "latest")) == [str(ITERS)]
  assert len(os.listdir(os.path.join(trained, "checkpoints", "best"))) == 1


def test_tiny_training_beats_the_random_policy_on_reach(trained):
  """The first iteration runs the untrained (random-init, stochastic) policy: training must get closer."""
  d = np.array([float(r["hand_object_dist"]) for r in read_csv(os.path.join(trained, "metrics.csv"))])
  assert d[-10:].mean() < 0.85 * d[:5].mean(), d.round(3)


def test_evaluate_writes_alpha_trace_and_summary(trained, tmp_path):
  """What `python -m hrl_mjx.evaluate run_dir=R episodes=3` writes, through the function it calls (in this
  process, so that the next test reuses its traces; test_install runs the command itself)."""
  import shutil

  from hrl_mjx.evaluate import evaluate

  run = str(tmp_path / "run")  # the shared run stays read-only
  shutil.copytree(trained, run)
  evaluate(run, 3)
  rows = read_csv(os.path.join(run, "eval", "alpha_trace.csv"))
  assert list(rows[0]) == ["episode", "t", "alpha"] and len(rows) == 3 * 50
  alpha = np.array([float(r["alpha"]) for r in rows]).reshape(3, 50)
  assert np.all((alpha > 0) & (alpha < 1))
  np.testing.assert_array_equal(alpha[:, :10], alpha[:, :1].repeat(10, 1))  # tau = 10 windows
  mean = np.loadtxt(os.path.join(run, "eval", "alpha_mean.csv"), delimiter=",", skiprows=1)
  assert open(os.path.join(run, "eval", "alpha_mean.csv")).readline().strip() == "t,alpha_mean,alpha_sd"
  np.testing.assert_array_equal(mean[:, 0], np.arange(50))  # over the episodes, not over the steps
  np.testing.assert_allclose(mean[:, 1:], np.stack([alpha.mean(0), alpha.std(0)], 1), atol=2e-6)
  summary = json.load(open(os.path.join(run, "eval", "summary.json")))
  assert summary["episodes"] == 3 and 0 <= summary["success_rate"] <= 1 and summary["step"] == ITERS
  assert summary["near_start"] == 0.0  # the paper's home starts
  assert 0.01 - 1e-3 <= summary["final_finger_dist"] <= 0.09 + 1e-3  # fingertip sites: 1 cm closed, 9 cm open
  assert 0 <= summary["enclosed_rate"] <= summary["grasped_rate"]  # a grasp with the box between the pads


def test_evaluate_can_sample_the_actions_as_training_does(trained, tmp_path):
  """sample=True draws the actions, so alpha is not the deterministic alpha (the manager's Beta mean),
  and it writes eval_sampled/ beside an untouched eval/ (checkpoint=best: eval_best/); a non-bool is
  refused before anything runs."""
  import shutil

  from hrl_mjx.evaluate import evaluate

  run = str(tmp_path / "run")
  shutil.copytree(trained, run, ignore=shutil.ignore_patterns("eval*"))
  mean = evaluate(run, 3)
  before = open(os.path.join(run, "eval", "summary.json")).read()
  drawn = evaluate(run, 3, sample=True)
  assert (mean["sampled"], drawn["sampled"]) == (False, True)
  assert open(os.path.join(run, "eval", "summary.json")).read() == before
  a_mean, a_drawn = (np.loadtxt(os.path.join(run, d, "alpha_trace.csv"), delimiter=",", skiprows=1)[:, 2].reshape(3, 50)
                     for d in ("eval", "eval_sampled"))
  np.testing.assert_array_equal(a_drawn[:, :10], a_drawn[:, :1].repeat(10, 1))  # still one alpha per window
  assert np.abs(a_drawn - a_mean).max() > 1e-3
  best = evaluate(run, 3, checkpoint="best")
  assert json.load(open(os.path.join(run, "eval_best", "summary.json")))["checkpoint"] == "best" == best["checkpoint"]
  assert open(os.path.join(run, "eval", "summary.json")).read() == before
  with pytest.raises(UsageError, match="sample="):
    evaluate(run, 3, sample="yes")
  with pytest.raises(UsageError, match="seed="):
    evaluate(run, 3, seed="abc")


def test_multirun_one_folder_per_job_and_seeds_differ(trained, tmp_path):
  """`-m` sweeps a key into RUN_DIR/<job>; seed 0 reproduces the trained run, seed 1 does not."""
  sweep = tmp_path / "sweep"
  cli("hrl_mjx.train", "-m", "seed=0,1", *TINY, f"total_steps={STEPS_PER_ITER}", f"run_dir={sweep}")
  seeds = {OmegaConf.load(sweep / d / "config.yaml").seed: sweep / d for d in os.listdir(sweep) if (sweep / d).is_dir()}
  assert sorted(seeds) == [0, 1]
  first = {k: v for k, v in read_csv(os.path.join(trained, "metrics.csv"))[0].items() if k not in ("sps", "wall_s")}
  rows = {s: {k: v for k, v in read_csv(d / "metrics.csv")[0].items() if k not in ("sps", "wall_s")} for s, d in seeds.items()}
  assert rows[0] == first and rows[1] != first


@pytest.mark.parametrize("arg, key", [("tau=0", "tau"), ("tau=7", "tau"), ("mode=feudal", "mode"),
                                      ("alpha_bias=1.5", "alpha_bias"), ("env.c2=-1", "env.c2"), ("lr=0", "lr"),
                                      ("algo.num_minibatches=3", "num_minibatches"), ("envs=0", "envs"),
                                      ("algo.obs_clip=0", "obs_clip"), ("algo.obs_clip=true", "obs_clip"),
                                      ("algo.obs_std_min=-1", "obs_std_min"), ("algo.obs_std_min=null", "obs_std_min"),
                                      ("algo.worker_mean=sigmoid", "worker_mean"), ("algo.lr_schedule=cosine", "lr_schedule"),
                                      ("algo.log_std_min=0", "log_std_min"), ("algo.log_std_min=low", "log_std_min"),
                                      ("env.solver=pgs", "env.solver"), ("env.solver_iterations=0", "env.solver_iterations"),
                                      ("lr=inf", "lr"), ("algo.gamma=nan", "gamma"), ("env.c1=-inf", "env.c1"),
                                      ("env.object_x=[0.2,inf]", "env.object_x"), ("log_every=0", "log_every"),
                                      ("checkpoint_every=0", "checkpoint_every"), ("seed=-1", "seed"),
                                      (f"seed={2**63}", "seed"), ("skill_runs=[a,b]", "skill_runs"),
                                      ("flat_subtask=reacher", "flat_subtask")])
def test_bad_values_name_the_key(arg, key):
  with pytest.raises(UsageError, match=key):
    build_configs(compose([arg]))


@pytest.mark.parametrize("arg, key", [("tau=0", "tau"), ("resume=/nonexistent/run", "resume"),
                                      ("experiment=nope", "experiment/nope"), ("tua=5", "tua"), ("logger=mlflow", "logger")])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, arg, key):
  proc = cli("hrl_mjx.train", arg, f"run_dir={tmp_path / 'r'}", check=False)
  assert proc.returncode == 2
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert len(lines) == 1 and key in lines[0] and "Traceback" not in proc.stderr
  assert not (tmp_path / "r").exists()


def test_a_sub_task_the_task_lacks_is_one_line_exit_2_nothing_written(tmp_path):
  proc = cli("hrl_mjx.train", "mode=flat", "flat_reward=blended", "flat_subtask=place", f"run_dir={tmp_path / 'r'}",
             check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and lines == ["error: flat_subtask='place' is invalid: must be one of reacher, gripper"], \
      proc.stderr[-2000:]
  assert not (tmp_path / "r").exists()


def test_a_multirun_checks_every_job_before_the_first_starts(tmp_path):
  from hrl_mjx.cli import multirun_jobs

  assert multirun_jobs(["tau=5,10", "seed=range(0,2)", "envs=8"]) == [
      ["tau=5", "seed=0", "envs=8"], ["tau=5", "seed=1", "envs=8"], ["tau=10", "seed=0", "envs=8"],
      ["tau=10", "seed=1", "envs=8"]]
  proc = cli("hrl_mjx.train", "-m", *TINY, "tau=10,0", f"run_dir={tmp_path / 'sweep'}", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and "tau=0 is invalid" in lines[0] and "multirun job 1" in lines[0], \
      proc.stderr[-2000:]
  assert not (tmp_path / "sweep").exists()


def test_evaluate_of_a_missing_run_writes_nothing(tmp_path):
  proc = cli("hrl_mjx.evaluate", f"run_dir={tmp_path / 'none'}", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and "run_dir=" in lines[0], proc.stderr[-2000:]
  assert not (tmp_path / "none").exists()


@pytest.mark.parametrize("extra", [[], ["overwrite=no"], ["overwrite=off"], ["overwrite=false"]])
def test_existing_run_is_not_overwritten(trained, extra):
  """Also when overwrite is given a false-like YAML word (no, off, false: each means false, not a non-empty string)."""
  before = open(os.path.join(trained, "metrics.csv")).read()
  proc = cli("hrl_mjx.train", *TINY, f"run_dir={trained}", *extra, check=False)
  assert proc.returncode == 2 and "already holds a run" in proc.stderr
  assert open(os.path.join(trained, "metrics.csv")).read() == before


def test_enclosed_counts_only_a_grasp_with_the_box_between_the_pads():
  """Two episodes whose pads both touch the box: one with the claw round it (4 cm), one shut (1 cm) on
  its top face. Both count as grasped; only the first as enclosed."""
  from types import SimpleNamespace

  from hrl_mjx.evaluate import summarize

  T = 4
  touch = np.array([[0, 0], [1, 1], [1, 1], [0, 0]], np.float32)  # [T, episodes]
  flags = np.zeros((T, 2, 3), np.float32)
  flags[1:, :, 1] = 1.0  # ever grasped from step 1
  info = {"grasped": touch, "finger_dist": np.array([[0.09, 0.09], [0.04, 0.01], [0.04, 0.01], [0.09, 0.01]]),
          "ep_flags": flags, "ep_task_return": np.ones((T, 2)), "success": np.zeros((T, 2)),
          "hand_object_dist": np.full((T, 2), 0.05)}
  s = summarize(SimpleNamespace(alpha=np.full((T, 2), 0.5), info=info), enclosed_width=0.025)
  assert s["grasped_rate"] == 1.0 and s["enclosed_rate"] == 0.5
  assert s["final_finger_dist"] == pytest.approx(0.05)


def test_wandb_logger_writes_the_rows_offline(tmp_path, monkeypatch):
  """logger=wandb (offline: no account, no network) logs every metrics row beside metrics.csv and TensorBoard."""
  import glob

  monkeypatch.setenv("WANDB_MODE", "offline")
  monkeypatch.setenv("WANDB_SILENT", "true")
  run_dir = tmp_path / "run"
  train(run_dir, 2, "logger=wandb", "wandb_project=hrl_mjx_test")
  rows = read_csv(run_dir / "metrics.csv")
  files = glob.glob(str(run_dir / "wandb" / "offline-run-*" / "run-*.wandb"))
  assert len(rows) == 2 and len(files) == 1, files
  data = open(files[0], "rb").read()
  for key in ("episode_return", "worker_policy_loss", "subtask_reacher", "hrl_mjx_test"):
    assert key.encode() in data, key
  for row in rows:  # the values themselves, as W&B writes them (JSON)
    assert json.dumps(float(row["worker_policy_loss"])).encode() in data
  assert any(f.startswith("events.out.tfevents") for f in os.listdir(run_dir / "tb"))
