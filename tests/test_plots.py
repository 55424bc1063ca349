"""hrl_mjx.plots on small run folders written here (no training): curves, bands, labels, table, CLI."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from omegaconf import OmegaConf
from PIL import Image

from cli_utils import ROOT
from hrl_mjx import plots

EPISODES = np.array([32.0, 64.0, 96.0, 128.0])


def write_run(path, returns, alpha_mean, alpha_std=(0.1, 0.1, 0.1, 0.1), tau=10, trace=None):
  """A run folder as hrl_mjx.train and hrl_mjx.evaluate leave it (only the files plots reads)."""
  os.makedirs(path, exist_ok=True)
  with open(os.path.join(path, "metrics.csv"), "w") as f:
    f.write("iteration,env_steps,episodes,episode_return,alpha_mean,alpha_std,success_rate\n")
    for i, (e, r, a, s) in enumerate(zip(EPISODES, returns, alpha_mean, alpha_std)):
      f.write(f"{i + 1},{(i + 1) * 1600},{e},{'nan' if r is None else r},{a},{s},{0.25 * i}\n")
  OmegaConf.save(OmegaConf.create({"tau": tau, "seed": int(returns[0] or 0), "run_dir": path, "env": {"c1": -1.0}}),
                 os.path.join(path, "config.yaml"))
  if trace is not None:  # {episode: [alpha per step]}
    os.makedirs(os.path.join(path, "eval"), exist_ok=True)
    with open(os.path.join(path, "eval", "alpha_trace.csv"), "w") as f:
      f.write("episode,t,alpha\n")
      for e, alphas in trace.items():
        f.writelines(f"{e},{t},{a}\n" for t, a in enumerate(alphas))
    with open(os.path.join(path, "eval", "summary.json"), "w") as f:
      json.dump({"success_rate": 0.5, "episode_return": 7.0}, f)
  return str(path)


@pytest.fixture
def seeds(tmp_path):
  """A multirun folder with two seeds; seed 1 finished no episode in iteration 2 (NaN return)."""
  a = write_run(tmp_path / "sweep" / "0", [1.0, 2.0, 3.0, 4.0], [0.5, 0.6, 0.7, 0.8], trace={0: [0.1] * 4, 1: [0.9, 0.9, 0.2, 0.2]})
  b = write_run(tmp_path / "sweep" / "1", [3.0, None, 5.0, 8.0], [0.3, 0.4, 0.5, 0.95], alpha_std=(0.2,) * 4)
  return str(tmp_path / "sweep"), a, b


def test_seed_curve_mean_and_bands_skip_nan_rows(seeds):
  _, a, b = seeds
  x, mean, lo, hi = plots.seed_curve([a, b], "episode_return")
  np.testing.assert_array_equal(x, EPISODES)
  b_interp = np.array([3.0, 4.0, 5.0, 8.0])  # the NaN row is interpolated between its neighbours
  np.testing.assert_allclose(mean, (np.array([1, 2, 3, 4]) + b_interp) / 2)
  np.testing.assert_allclose(lo, [1, 2, 3, 4])
  np.testing.assert_allclose(hi, b_interp)
  _, mean, lo, hi = plots.seed_curve([a, b], "episode_return", band="std")
  np.testing.assert_allclose(hi - mean, np.abs(b_interp - [1, 2, 3, 4]) / 2)
  np.testing.assert_allclose(mean - lo, hi - mean)
  with pytest.raises(ValueError, match="band"):
    plots.seed_curve([a], "episode_return", band="iqr")


def test_plot_return_draws_mean_and_band_and_saves_png(seeds, tmp_path):
  folder, a, b = seeds
  out = tmp_path / "p" / "return.png"
  fig = plots.plot_return(folder, out)  # the multirun folder stands for its two seeds
  ax = fig.axes[0]
  np.testing.assert_allclose(ax.lines[0].get_ydata(), [2.0, 3.0, 4.0, 6.0])
  assert len(ax.collections) == 1  # the min/max band
  assert Image.open(out).size == (768, 480)
  single = plots.plot_return(a).axes[0]
  assert len(single.collections) == 0 and list(single.lines[0].get_ydata()) == [1, 2, 3, 4]
  labelled = plots.plot_return({"tau 5": a, "tau 10": [a, b]}).axes[0]
  assert [t.get_text() for t in labelled.get_legend().get_texts()] == ["tau 5", "tau 10 (2 seeds)"]


def test_plot_alpha_training_band_is_alpha_std_clipped(seeds, tmp_path):
  _, _, b = seeds
  ax = plots.plot_alpha_training(b, tmp_path / "alpha.png").axes[0]
  np.testing.assert_allclose(ax.lines[0].get_ydata(), [0.3, 0.4, 0.5, 0.95])
  band = ax.collections[0].get_paths()[0].vertices[:, 1]
  assert band.max() == pytest.approx(1.0) and band.min() == pytest.approx(0.1)  # 0.95 + 0.2 clipped to 1
  assert (tmp_path / "alpha.png").stat().st_size > 0


def test_plot_alpha_eval_shows_the_last_episode(seeds, tmp_path):
  _, a, b = seeds
  ax = plots.plot_alpha_eval([a, b], tmp_path / "trace.png").axes[0]  # b has no trace: skipped
  assert len(ax.lines) == 1
  np.testing.assert_allclose(ax.lines[0].get_ydata(), [0.9, 0.9, 0.2, 0.2])
  np.testing.assert_allclose(plots.plot_alpha_eval(a, episode=0).axes[0].lines[0].get_ydata(), [0.1] * 4)
  with pytest.raises(FileNotFoundError, match="hrl_mjx.evaluate"):
    plots.plot_alpha_eval(b)


def test_plot_alpha_eval_mean_is_over_all_episodes_with_an_sd_band(seeds, tmp_path):
  """Without eval/alpha_mean.csv the mean is over the trace's episodes, step by step; with it (as
  hrl_mjx.evaluate writes it, over episodes the trimmed trace no longer keeps) that file wins."""
  _, a, b = seeds
  t, mean, sd = plots.read_alpha_mean(a)
  np.testing.assert_array_equal(t, [0, 1, 2, 3])
  np.testing.assert_allclose(mean, [0.5, 0.5, 0.15, 0.15])
  np.testing.assert_allclose(sd, [0.4, 0.4, 0.05, 0.05])
  ax = plots.plot_alpha_eval_mean([a, b], tmp_path / "mean.png").axes[0]  # b has no trace: skipped
  assert len(ax.lines) == 1 and len(ax.collections) == 1
  np.testing.assert_allclose(ax.lines[0].get_ydata(), mean)
  band = ax.collections[0].get_paths()[0].vertices[:, 1]
  assert band.min() == pytest.approx(0.1) and band.max() == pytest.approx(0.9)
  with open(os.path.join(a, "eval", "alpha_mean.csv"), "w") as f:
    f.write("t,alpha_mean,alpha_sd\n0,0.7,0.5\n1,0.3,0.0\n")
  t, mean, sd = plots.read_alpha_mean(a)
  np.testing.assert_array_equal(t, [0, 1])
  np.testing.assert_allclose(mean, [0.7, 0.3])
  np.testing.assert_allclose(sd, [0.5, 0.0])
  band = plots.plot_alpha_eval_mean(a).axes[0].collections[0].get_paths()[0].vertices[:, 1]
  assert band.max() == pytest.approx(1.0) and band.min() == pytest.approx(0.2)  # 0.7 +- 0.5 clipped to [0, 1]
  with pytest.raises(FileNotFoundError, match="hrl_mjx.evaluate"):
    plots.plot_alpha_eval_mean(b)


def test_a_figure_of_many_lines_gives_each_its_own_colour():
  from hrl_mjx.plots import _axes

  fig, ax = _axes(None, "t", "x", "y")
  colors = [ax.plot([0, 1], [i, i])[0].get_color() for i in range(12)]
  assert len(set(colors)) == 12


def test_config_labels_name_the_keys_that_differ(tmp_path):
  runs = [write_run(tmp_path / f"r{t}", [1.0] * 4, [0.5] * 4, tau=t) for t in (5, 10)]
  assert plots.config_labels(runs) == ["tau=5", "tau=10"]  # seed and run_dir differ too but are skipped
  same = [write_run(tmp_path / f"s{i}", [float(i)] * 4, [0.5] * 4) for i in (1, 2)]
  assert plots.config_labels(same) == [os.path.normpath(r) for r in same]
  # A config written before a key existed lacks it: that alone does not tell the runs apart.
  newer = OmegaConf.load(os.path.join(same[1], "config.yaml"))
  newer.env.wall_cost = 0.0
  OmegaConf.save(newer, os.path.join(same[1], "config.yaml"))
  assert plots.config_labels(same) == [os.path.normpath(r) for r in same]
  assert plots.config_labels([runs[0], same[1]]) == ["tau=5", "tau=10"]
  # A flat run's label leaves out the manager's keys, a hierarchical run's the flat ones.
  for run, mode, manager_reward, flat_reward in ((runs[0], "hierarchical", "blended", "task"), (same[0], "flat", "task", "blended")):
    cfg = OmegaConf.load(os.path.join(run, "config.yaml"))
    cfg.mode, cfg.manager_reward, cfg.flat_reward = mode, manager_reward, flat_reward
    OmegaConf.save(cfg, os.path.join(run, "config.yaml"))
  assert plots.config_labels([runs[0], same[0]]) == ["manager_reward=blended mode=hierarchical tau=5",
                                                     "flat_reward=blended mode=flat tau=10"]


def test_tail_mean_is_a_window_in_env_steps_not_in_rows():
  steps = np.arange(100.0, 1001.0, 100.0)
  ret = np.full(10, np.nan)
  ret[[0, 1, 8]] = [1.0, 2.0, 9.0]  # episodes ended early in the run and once near its end
  m = {"env_steps": steps, "episode_return": ret}
  assert plots.tail_mean(m, "episode_return", 0.25) == 9.0  # the last 3 finite rows would give 4.0
  assert plots.tail_mean(m, "episode_return", 0.95) == 4.0
  ret[8] = np.nan  # no episode end in the window: the last one, not NaN
  assert plots.tail_mean(m, "episode_return", 0.25) == 2.0
  assert np.isnan(plots.tail_mean({"env_steps": steps, "x": np.full(10, np.nan)}, "x"))
  assert np.isnan(plots.tail_mean(m, "missing"))


def test_summary_table(seeds):
  _, a, b = seeds
  rows = plots.summary_table({"both": [a, b], "a": a}, last_frac=0.5)
  assert [r["setting"] for r in rows] == ["both", "a"] and rows[0]["runs"] == 2
  assert rows[0]["return"] == pytest.approx(((3 + 4) / 2 + (5 + 8) / 2) / 2)  # finite rows of the last 3,200 steps
  assert rows[1]["return_std"] == 0 and rows[1]["eval_success_rate"] == 0.5 and rows[0]["env_steps"] == 6400
  table = plots.format_table(rows)
  assert table.splitlines()[0].startswith("| setting | runs") and len(table.splitlines()) == 4


def test_cli_writes_four_pngs(seeds, tmp_path):
  folder, _, _ = seeds
  out = tmp_path / "figs"
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.plots", folder, "--out", str(out), "--band", "std"],
                        cwd=ROOT, capture_output=True, text=True, timeout=120)
  assert proc.returncode == 0, proc.stderr
  assert sorted(os.listdir(out)) == ["alpha_eval.png", "alpha_eval_mean.png", "alpha_training.png", "return.png"]
  assert "| setting |" in proc.stdout


def test_cli_bad_run_dir_exit_2_nothing_written(tmp_path):
  (tmp_path / "empty").mkdir()
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.plots", str(tmp_path / "empty"), "--out", str(tmp_path / "o")],
                        cwd=ROOT, capture_output=True, text=True, timeout=120)
  lines = proc.stderr.strip().splitlines()
  assert proc.returncode == 2 and len(lines) == 1 and "metrics.csv" in lines[0]
  assert not (tmp_path / "o").exists()


def test_cli_several_multirun_folders_are_several_settings(tmp_path):
  """A sweep's cells, each a multirun folder of seeds, get one row (and one band) each, named by folder."""
  for cell, base in (("exp1_tau5", 1.0), ("exp1_tau10", 10.0)):
    for seed in (0, 1):
      write_run(tmp_path / cell / str(seed), [base + seed] * 4, [0.5] * 4)
  args = [str(tmp_path / "exp1_tau5"), str(tmp_path / "exp1_tau10"), "--out", str(tmp_path / "figs")]
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.plots", *args], cwd=ROOT, capture_output=True, text=True, timeout=120)
  assert proc.returncode == 0, proc.stderr
  rows = [line.split("|")[1:4] for line in proc.stdout.splitlines() if line.startswith("| exp1")]
  assert [[c.strip() for c in r] for r in rows] == [["exp1_tau5", "2", "6400"], ["exp1_tau10", "2", "6400"]]
  seeds_given_one_by_one = [str(tmp_path / "exp1_tau5" / "0"), str(tmp_path / "exp1_tau5" / "1")]
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.plots", *seeds_given_one_by_one, "--out", str(tmp_path / "f2")],
                        cwd=ROOT, capture_output=True, text=True, timeout=120)
  assert proc.returncode == 0 and "|  | 2 | 6400 |" in proc.stdout  # run folders stay seeds of one setting


def test_alpha_eval_names_each_seed_of_a_setting(tmp_path):
  a = write_run(tmp_path / "cell" / "0", [1.0] * 4, [0.5] * 4, trace={0: [0.9, 0.1]})
  b = write_run(tmp_path / "cell" / "1", [3.0] * 4, [0.5] * 4, trace={0: [0.8, 0.2]})
  legend = plots.plot_alpha_eval({"exp1": [a, b]}).axes[0].get_legend()
  assert [t.get_text() for t in legend.get_texts()] == ["exp1 seed 1", "exp1 seed 3"]  # config seeds, not folders


def test_alpha_training_prefers_per_episode_alpha(tmp_path):
  """A run that logs episode_alpha_*: the episode mean is drawn (not alpha_mean, which an iteration that cuts
  episodes skews), with the start and end lines, and the summary table's alpha_mean is the episode mean."""
  path = tmp_path / "new"
  os.makedirs(path)
  rows = [(0.9, "0.6,0.9,0.1"), (0.4, "nan,nan,nan"), (0.8, "0.5,0.9,0.1"), (0.3, "0.4,0.9,0.1")]
  with open(path / "metrics.csv", "w") as f:
    f.write("iteration,env_steps,episodes,episode_return,alpha_mean,alpha_std,success_rate,"
            "episode_alpha_mean,episode_alpha_start,episode_alpha_end\n")
    f.writelines(f"{i + 1},{(i + 1) * 1600},{EPISODES[i]},{1.0 + i},{a},0.1,0.0,{ep}\n" for i, (a, ep) in enumerate(rows))
  ax = plots.plot_alpha_training(str(path)).axes[0]
  np.testing.assert_allclose(ax.lines[0].get_ydata(), [0.6, 0.5, 0.4])  # the NaN row dropped
  np.testing.assert_allclose(ax.lines[1].get_ydata(), [0.9] * 3)
  np.testing.assert_allclose(ax.lines[2].get_ydata(), [0.1] * 3)
  assert [t.get_text() for t in ax.get_legend().get_texts()] == ["episode mean", "episode start", "episode end"]
  # The last half in env steps is rows 3 and 4: episode means 0.5 and 0.4 (their alpha_mean: 0.8 and 0.3).
  assert plots.summary_table(str(path), last_frac=0.5)[0]["alpha_mean"] == pytest.approx(0.45)


def test_flat_task_runs_have_no_alpha_to_draw(seeds, tmp_path):
  """Flat PPO on the task reward logs and evaluates with a stand-in alpha of 0.5: the alpha figures leave its
  runs out and the table shows no alpha for it, while a blended run beside it is drawn as before."""
  _, a, _ = seeds
  task = write_run(tmp_path / "task" / "0", [2.0] * 4, [0.5] * 4, trace={0: [0.5] * 4})
  cfg = OmegaConf.load(os.path.join(task, "config.yaml"))
  cfg.mode, cfg.flat_reward = "flat", "task"
  OmegaConf.save(cfg, os.path.join(task, "config.yaml"))
  assert not plots.pays_alpha(task) and plots.pays_alpha(a)
  runs = {"task": task, "exp1": a}
  ax = plots.plot_alpha_training(runs).axes[0]
  assert [t.get_text() for t in ax.get_legend().get_texts()] == ["exp1"]
  np.testing.assert_allclose(ax.lines[0].get_ydata(), [0.5, 0.6, 0.7, 0.8])
  assert [line.get_label() for line in plots.plot_alpha_eval(runs).axes[0].lines] == ["exp1"]
  rows = plots.summary_table(runs)
  assert rows[0]["alpha_mean"] is None and rows[1]["alpha_mean"] == pytest.approx(0.8)
  assert "| task | 1 | 6400 | 2.000 | 0.000 | - |" in plots.format_table(rows)
  only_task = plots.plot_alpha_training(task).axes[0]
  assert not only_task.lines and only_task.get_legend() is None and "no alpha" in only_task.texts[0].get_text()
  with pytest.raises(FileNotFoundError, match="alpha_trace"):
    plots.plot_alpha_eval(task)
