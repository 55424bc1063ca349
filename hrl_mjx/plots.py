"""Plots of run folders, one PNG each: total reward over training, alpha over training, alpha in the
last evaluation episode and its mean over all the evaluation episodes (over K > 2 sub-tasks also each
sub-task's weight over training and over the evaluation episodes); and a table of final figures for
comparing settings.

    python -m hrl_mjx.plots RUN_DIR [RUN_DIR ...] --out DIR

Several run folders (or one multirun folder, RUN_DIR/0, RUN_DIR/1, ...) are taken as seeds of one setting:
a mean line with a min/max (or std) band. Several multirun folders (a sweep's cells, OUT/exp1_tau5
OUT/exp1_tau10 ...) are one setting each, labelled by folder name. `--compare` draws one line per run.
In Python, `runs` is a folder, a list of folders (seeds of one setting) or a dict {label: folder or list}.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from typing import Union

import numpy as np

from hrl_mjx.cli import UsageError
from hrl_mjx.config import is_number
from hrl_mjx.runs import check_out_dir, pays_alpha, read_config  # pays_alpha: re-exported, the benchmarks read it here

try:
  from matplotlib import colormaps
  from matplotlib.figure import Figure
except ImportError as e:  # matplotlib comes with the plots extra
  MISSING = 'hrl_mjx.plots needs matplotlib: pip install "hrl_mjx[plots]"'
  if __name__ == "__main__":
    sys.exit(f"error: {MISSING}")
  raise ImportError(MISSING) from e

# 20 distinct colours: tab20's ten dark shades first (close to matplotlib's default ten), then its light ones,
# so a figure of many cells and seeds does not reuse a colour after ten lines.
COLORS = colormaps["tab20"].colors[::2] + colormaps["tab20"].colors[1::2]

Runs = Union[str, "os.PathLike[str]", list, dict]
BANDS = ("minmax", "std")
LABEL_SKIP = {"run_dir", "resume", "overwrite", "seed", "log_every", "checkpoint_every"}  # never tell settings apart
# Keys a run of one mode does not read: left out of that run's label (a flat run's manager_reward says nothing).
UNUSED_KEYS = {"flat": {"manager_reward", "manager_action", "manager_lr", "alpha_bias", "bias_after", "worker_sees_alpha",
                        "reacher_run", "gripper_run", "skill_runs"},
               "hierarchical": {"flat_reward", "flat_alpha", "flat_alpha_schedule", "flat_subtask"}}


EPISODE_ALPHA = ("episode_alpha_mean", "episode_alpha_start", "episode_alpha_end")
ALPHA_TRACE = os.path.join("eval", "alpha_trace.csv")


def _refuse(run_dir, name: str, why: str):
  raise UsageError(f"RUN_DIR={os.fspath(run_dir)!r} is invalid: its {name} {why}")


def read_table(run_dir, name: str, needs: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
  """RUN_DIR/<name>, a CSV file with a header row, as columns of floats (NaN where a cell is empty), in the header's
  order; UsageError naming the run and the file where it is no text, has no header or no rows, a row of another
  length than the header's, a cell that is no number, or lacks a column of `needs`."""
  try:
    with open(os.path.join(run_dir, name), newline="") as f:
      reader = csv.reader(f)
      header = next(reader, [])
      rows = [(reader.line_num, row) for row in reader if row]
  except UnicodeDecodeError:
    _refuse(run_dir, name, "is not text")
  except (OSError, csv.Error) as e:
    _refuse(run_dir, name, f"cannot be read ({type(e).__name__}: {e})")
  if not header:
    _refuse(run_dir, name, "is empty: it has no header")
  if not rows:
    _refuse(run_dir, name, "has a header and no rows")
  missing = [k for k in needs if k not in header]
  if missing:
    shown = ", ".join(header[:12]) + (", ..." if len(header) > 12 else "")
    _refuse(run_dir, name, f"has no column {missing[0]!r} (it has {shown})")
  columns = [[] for _ in header]
  for line, row in rows:
    if len(row) != len(header):
      _refuse(run_dir, name, f"line {line} has {len(row)} fields, its header {len(header)}")
    for key, column, cell in zip(header, columns, row):
      try:
        column.append(float(cell) if cell.strip() else np.nan)
      except ValueError:
        _refuse(run_dir, name, f"line {line}: {cell[:40]!r} in column {key!r} is no number")
  return {k: np.array(c) for k, c in zip(header, columns)}


def read_metrics(run_dir, needs: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
  """RUN_DIR/metrics.csv as columns of floats (NaN where an iteration finished no episode); UsageError (a ValueError)
  naming the run where the file is missing, malformed or lacks a column of `needs`."""
  return read_table(run_dir, "metrics.csv", needs)


def tail_mean(metrics: dict[str, np.ndarray], key: str, last_frac: float = 0.25) -> float:
  """The mean of `key`'s finite values over the last `last_frac` of training, measured in env steps (the
  rows whose env_steps is above (1 - last_frac) of the last row's), or its last finite value if that window
  holds none; NaN if the column has no finite value.

  A window in env steps, not in rows: iterations that finish no episode log NaN, so the last N finite rows
  of a 2M-step run of 500-step episodes can span the whole run while those of a 20M-step run span its end.
  """
  v = metrics.get(key, np.array([np.nan]))
  finite = np.isfinite(v)
  if not finite.any():
    return float("nan")
  steps = metrics.get("env_steps", np.arange(1, v.size + 1, dtype=float))
  window = finite & (steps > (1.0 - last_frac) * steps[-1])
  return float(v[window].mean()) if window.any() else float(v[finite][-1])


def read_alpha_trace(run_dir, episode: int | None = None) -> tuple[np.ndarray, np.ndarray]:
  """(t, alpha) of one episode of RUN_DIR/eval/alpha_trace.csv (written by hrl_mjx.evaluate); the last by default."""
  trace = read_table(run_dir, ALPHA_TRACE, ("episode", "t", "alpha"))
  episodes = trace["episode"]
  episode = int(np.nanmax(episodes)) if episode is None else episode
  picked = sorted(zip(trace["t"][episodes == episode], trace["alpha"][episodes == episode]))
  if not picked:
    _refuse(run_dir, ALPHA_TRACE, f"has no episode {episode}")
  t, alpha = np.array(picked).T
  return t.astype(int), alpha


def read_alpha_mean(run_dir) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """(t, mean, sd) of alpha over RUN_DIR's evaluation episodes at each step: eval/alpha_mean.csv where
  hrl_mjx.evaluate wrote one, else the mean over the episodes that eval/alpha_trace.csv keeps."""
  name = os.path.join("eval", "alpha_mean.csv")
  if os.path.isfile(os.path.join(run_dir, name)):
    m = read_table(run_dir, name, ("t", "alpha_mean", "alpha_sd"))
    return m["t"].astype(int), m["alpha_mean"], m["alpha_sd"]
  a = read_table(run_dir, ALPHA_TRACE, ("episode", "t", "alpha"))
  episodes = len(np.unique(a["episode"]))  # every episode has the same steps: sort by (episode, t), one row each
  if a["alpha"].size % episodes:
    _refuse(run_dir, ALPHA_TRACE, "holds episodes of different lengths")
  alpha = a["alpha"][np.lexsort((a["t"], a["episode"]))].reshape(episodes, -1)
  return np.arange(alpha.shape[1]), alpha.mean(0), alpha.std(0)


def expand_runs(paths) -> list[str]:
  """Run folders: a folder holding metrics.csv, or a multirun folder whose numbered jobs do."""
  runs = []
  for path in [paths] if isinstance(paths, (str, os.PathLike)) else paths:
    path = os.fspath(path)
    if os.path.isfile(os.path.join(path, "metrics.csv")):
      runs.append(path)
      continue
    jobs = sorted((d for d in os.listdir(path) if d.isdigit() and os.path.isfile(os.path.join(path, d, "metrics.csv"))),
                  key=int) if os.path.isdir(path) else []
    if not jobs:
      raise FileNotFoundError(f"{path!r} holds no metrics.csv (neither a run folder nor a multirun folder of runs)")
    runs += [os.path.join(path, d) for d in jobs]
  return runs


def config_labels(runs: list[str]) -> list[str]:
  """A label per run from the config keys whose values differ between the runs (e.g. 'tau=5 alpha_bias=0.5');
  the folders when no key tells them apart. Keys that only some of the configs hold are not compared, and a
  run's label leaves out the keys its mode does not read (UNUSED_KEYS)."""
  from omegaconf import OmegaConf

  def flat(d, prefix=""):
    out = {}
    for k, v in d.items():
      out |= flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v}
    return out

  cfgs = []
  for run in runs:
    path = os.path.join(run, "config.yaml")
    saved = read_config(run, "RUN_DIR") if os.path.isfile(path) else None  # saved resolved: nothing to resolve
    cfgs.append(flat(OmegaConf.to_container(saved)) if saved is not None else {})
  # A key that some configs lack (written before the key existed) does not tell runs apart.
  keys = sorted(set.intersection(*(set(c) for c in cfgs)) - LABEL_SKIP) if cfgs else []
  differ = [k for k in keys if len({repr(c[k]) for c in cfgs}) > 1]
  labels = [" ".join(f"{k}={c.get(k)}" for k in differ if k not in UNUSED_KEYS.get(c.get("mode"), ())) for c in cfgs]
  return labels if all(labels) and len(set(labels)) == len(labels) else [os.path.normpath(r) for r in runs]


def folder_labels(paths: list[str]) -> list[str]:
  """Labels for the folders `paths`: their last names where those differ, else their whole paths."""
  names = [os.path.basename(os.path.normpath(p)) for p in paths]
  return names if len(set(names)) == len(names) else [os.path.normpath(p) for p in paths]


def _groups(runs: Runs) -> dict[str, list[str]]:
  if isinstance(runs, dict):
    return {str(label): expand_runs(r) for label, r in runs.items()}
  return {"": expand_runs(runs)}


def seed_curve(runs: list, y: str, x: str = "episodes", band: str = "minmax"):
  """(x, mean, low, high) of column `y` over the seeds `runs` (run folders, or their `read_metrics`
  columns), on the x values all of them reached.

  Rows where `y` is NaN (no episode finished in that iteration) are dropped before interpolating.
  band: minmax (the seeds' range) or std (mean +- one standard deviation).
  """
  if band not in BANDS:
    raise ValueError(f"band={band!r} is invalid: must be one of {', '.join(BANDS)}")
  curves = []
  for run in runs:
    m = run if isinstance(run, dict) else read_metrics(run, (x, y))
    lacking = [k for k in (x, y) if k not in m]
    if lacking:
      raise UsageError(f"a run's metrics have no column {lacking[0]!r} (seed_curve draws {y} over {x})")
    ok = np.isfinite(m[y]) & np.isfinite(m[x])
    if ok.any():
      curves.append((m[x][ok], m[y][ok]))
  if not curves:
    return (np.array([]),) * 4
  lo_x, hi_x = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
  grid = curves[0][0][(curves[0][0] >= lo_x) & (curves[0][0] <= hi_x)]
  ys = np.stack([np.interp(grid, cx, cy) for cx, cy in curves])
  mean = ys.mean(0)
  if band == "std":
    return grid, mean, mean - ys.std(0), mean + ys.std(0)
  return grid, mean, ys.min(0), ys.max(0)


def _axes(ax, title, xlabel, ylabel):
  fig = None
  if ax is None:
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.set_prop_cycle(color=COLORS)
  ax.set_title(title)
  ax.set_xlabel(xlabel)
  ax.set_ylabel(ylabel)
  ax.grid(alpha=0.3)
  return fig or ax.figure, ax


def _finish(fig, ax, out, legend):
  if legend:
    ax.legend(fontsize="small")
  if out is not None:
    save(fig, out)
  return fig


def save(fig, out) -> None:
  """The figure as a PNG at `out`, its folder made if need be."""
  os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
  fig.savefig(out, dpi=120)


def plot_return(runs: Runs, out=None, band: str = "minmax", ax=None, title: str = "Total reward per episode") -> Figure:
  """Episode return (the env's task reward summed over an episode) over training episodes."""
  fig, ax = _axes(ax, title, "training episodes", "episode return")
  groups = _groups(runs)
  for label, members in groups.items():
    x, mean, lo, hi = seed_curve(members, "episode_return", band=band)
    n = len(members)
    name = label or ("episode_return" if n == 1 else f"mean of {n} runs")
    line, = ax.plot(x, mean, label=f"{name} ({n} seeds)" if label and n > 1 else name)
    if n > 1:
      ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0,
                      label=None if label else ("min/max" if band == "minmax" else "+- std"))
  return _finish(fig, ax, out, legend=True)


def plot_alpha_training(runs: Runs, out=None, ax=None, title: str = "Manager's alpha during training") -> Figure:
  """alpha over training episodes.

  Runs that log per-episode alpha (episode_alpha_mean, _start, _end: every run since those metrics exist):
  the episode mean with the seeds' min/max band, and the episodes' first-step (dashed) and last-step
  (dotted) alpha. Older runs: alpha_mean over each iteration's steps with a +- alpha_std band; those depend
  on where iterations cut episodes (a 500-step episode is 12.5 iterations of 40 steps).
  """
  fig, ax = _axes(ax, title, "training episodes", "alpha")
  groups = {label: paid for label, members in _groups(runs).items() if (paid := [r for r in members if pays_alpha(r)])}
  ends = False
  for label, members in groups.items():
    metrics = {run: read_metrics(run) for run in members}
    per_episode = all("episode_alpha_mean" in m for m in metrics.values())
    for run, m in metrics.items():
      lacking = [k for k in ("episodes", *(EPISODE_ALPHA if per_episode else ("alpha_mean", "alpha_std"))) if k not in m]
      if lacking:
        _refuse(run, "metrics.csv", f"has no column {lacking[0]!r}, which the alpha figure draws")
    n, members = len(metrics), list(metrics.values())
    if per_episode:
      x, mean, lo, hi = seed_curve(members, "episode_alpha_mean")
      line, = ax.plot(x, mean, label=label or "episode mean")
      if n > 1:
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0, label=None if label else "min/max")
      for key, style in (("episode_alpha_start", "--"), ("episode_alpha_end", ":")):
        x, mean, _, _ = seed_curve(members, key)
        ax.plot(x, mean, style, color=line.get_color(), lw=1)
      ends = True
      continue
    x, mean, _, _ = seed_curve(members, "alpha_mean")
    _, std, _, _ = seed_curve(members, "alpha_std")
    line, = ax.plot(x, mean, label=label or "alpha_mean")
    ax.fill_between(x, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), color=line.get_color(), alpha=0.25, lw=0,
                    label=None if label else "+- alpha_std")
  if not groups:
    ax.text(0.5, 0.5, "no alpha: flat PPO on the task reward", ha="center", va="center", transform=ax.transAxes)
  if ends:  # one legend entry per line style, not per setting
    ax.plot([], [], "--", color="gray", lw=1, label="episode start")
    ax.plot([], [], ":", color="gray", lw=1, label="episode end")
  ax.set_ylim(-0.02, 1.02)
  return _finish(fig, ax, out, legend=bool(groups))


def _seed(run: str) -> str:
  """The seed in run/config.yaml, else the folder's name (a multirun's job number)."""
  path = os.path.join(run, "config.yaml")
  seed = read_config(run, "RUN_DIR").get("seed") if os.path.isfile(path) else None
  return str(seed) if seed is not None else os.path.basename(os.path.normpath(run))


def has_alpha_trace(run_dir) -> bool:
  """Whether an evaluation of the run wrote eval/alpha_trace.csv and its alpha means something (pays_alpha)."""
  return os.path.isfile(os.path.join(run_dir, "eval", "alpha_trace.csv")) and pays_alpha(run_dir)


def _eval_lines(runs: Runs, out, ax, title: str, draw) -> Figure:
  """A figure of alpha over the steps of evaluation episodes: draw(ax, run, label) for each run that has
  one (has_alpha_trace), labelled by setting and, within a setting of several, by seed."""
  fig, ax = _axes(ax, title, "env step t", "alpha")
  groups = _groups(runs)
  drawn = 0
  for label, members in groups.items():
    members = [r for r in members if has_alpha_trace(r)]
    names = [f"seed {_seed(r)}" for r in members] if len(members) > 1 else [""] * len(members)
    for run, name in zip(members, names):
      draw(ax, run, " ".join(s for s in (label, name) if s) or None)
      drawn += 1
  if not drawn:
    raise FileNotFoundError("no run paid by alpha has eval/alpha_trace.csv: "
                            "run `python -m hrl_mjx.evaluate run_dir=RUN_DIR` first")
  ax.set_ylim(-0.02, 1.02)
  return _finish(fig, ax, out, legend=drawn > 1 or any(groups))


def plot_alpha_eval(runs: Runs, out=None, episode: int | None = None, ax=None,
                    title: str = "alpha in the last evaluation episode") -> Figure:
  """alpha over the steps of one evaluation episode (eval/alpha_trace.csv), one line per run that has one."""
  def draw(ax, run, label):
    ax.step(*read_alpha_trace(run, episode), where="post", label=label)
  return _eval_lines(runs, out, ax, title, draw)


def plot_alpha_eval_mean(runs: Runs, out=None, ax=None,
                         title: str = "alpha over the evaluation episodes (mean +- sd)") -> Figure:
  """Mean alpha at each step over a run's evaluation episodes (read_alpha_mean), with a +- sd band clipped to
  [0, 1], one line per run that has eval/alpha_trace.csv: unlike plot_alpha_eval's one episode, it says what
  the manager does across fresh object positions."""
  def draw(ax, run, label):
    t, mean, sd = read_alpha_mean(run)
    line, = ax.step(t, mean, where="post", label=label)
    ax.fill_between(t, np.clip(mean - sd, 0, 1), np.clip(mean + sd, 0, 1), step="post", alpha=0.15,
                    color=line.get_color(), linewidth=0)
  return _eval_lines(runs, out, ax, title, draw)


def weight_names(run_dir) -> list[str]:
  """The sub-tasks whose weights a run logs (its metrics' weight_<name> columns): in the task's order where an
  evaluation wrote it (eval/weights_mean.csv), else in the metrics' (alphabetical)."""
  logged = [k[len("weight_"):] for k in read_metrics(run_dir) if k.startswith("weight_")]
  if has_weights_mean(run_dir):
    ordered = list(read_weights_mean(run_dir)[1])
    if sorted(ordered) == sorted(logged):
      return ordered
  return logged


def plot_weights_training(runs: Runs, out=None, ax=None, title: str = "The manager's weights during training") -> Figure:
  """Each sub-task's weight (metrics' weight_<name>: the mean over an iteration's steps) over training, one
  line per sub-task and setting, the seeds' min/max band around it: the paper's figure 2 with K lines."""
  fig, ax = _axes(ax, title, "training episodes", "weight")
  drawn = 0
  for label, members in _groups(runs).items():
    names = weight_names(members[0])
    metrics = [read_metrics(r, ("episodes", *(f"weight_{n}" for n in names))) for r in members]
    for name in names:
      x, mean, lo, hi = seed_curve(metrics, f"weight_{name}")
      line, = ax.plot(x, mean, label=" ".join(s for s in (label, name) if s))
      if len(members) > 1:
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
      drawn += 1
  if not drawn:
    ax.text(0.5, 0.5, "no sub-task weights: flat PPO on the task reward", ha="center", va="center",
            transform=ax.transAxes)
  ax.set_ylim(-0.02, 1.02)
  return _finish(fig, ax, out, legend=bool(drawn))


def read_weights_mean(run_dir) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
  """(t, {name: (mean, sd)}) of each sub-task's weight over RUN_DIR's evaluation episodes at each step
  (eval/weights_mean.csv, written by hrl_mjx.evaluate)."""
  name = os.path.join("eval", "weights_mean.csv")
  m = read_table(run_dir, name, ("t",))
  names = [k[len("weight_"):-len("_mean")] for k in m if k.startswith("weight_") and k.endswith("_mean")]
  lacking = [n for n in names if f"weight_{n}_sd" not in m]
  if lacking:
    _refuse(run_dir, name, f"has no column 'weight_{lacking[0]}_sd' beside its _mean")
  return m["t"].astype(int), {n: (m[f"weight_{n}_mean"], m[f"weight_{n}_sd"]) for n in names}


def has_weights_mean(run_dir) -> bool:
  return os.path.isfile(os.path.join(run_dir, "eval", "weights_mean.csv"))


def plot_weights_eval_mean(runs: Runs, out=None, ax=None,
                           title: str = "The weights over the evaluation episodes (mean +- sd)") -> Figure:
  """Each sub-task's mean weight at each step of the evaluation episodes (eval/weights_mean.csv), a +- sd
  band, one line per sub-task and run: the paper's figure 4 with K lines."""
  fig, ax = _axes(ax, title, "env step t", "weight")
  drawn = 0
  for label, members in _groups(runs).items():
    members = [r for r in members if has_weights_mean(r)]
    for run in members:
      seed = f"seed {_seed(run)}" if len(members) > 1 else ""
      t, weights = read_weights_mean(run)
      for name, (mean, sd) in weights.items():
        line, = ax.step(t, mean, where="post", label=" ".join(s for s in (label, seed, name) if s))
        ax.fill_between(t, np.clip(mean - sd, 0, 1), np.clip(mean + sd, 0, 1), step="post", alpha=0.15,
                        color=line.get_color(), linewidth=0)
        drawn += 1
  if not drawn:
    raise FileNotFoundError("no run has eval/weights_mean.csv: run `python -m hrl_mjx.evaluate run_dir=RUN_DIR` first")
  ax.set_ylim(-0.02, 1.02)
  return _finish(fig, ax, out, legend=True)


def read_summary(run_dir) -> dict:
  """RUN_DIR/eval/summary.json (written by hrl_mjx.evaluate); UsageError naming the run where it is no JSON object
  with numbers for success_rate and episode_return."""
  name = os.path.join("eval", "summary.json")
  try:
    with open(os.path.join(run_dir, name)) as f:
      s = json.load(f)
  except (OSError, ValueError) as e:  # ValueError: no JSON, or no text
    _refuse(run_dir, name, f"cannot be read ({type(e).__name__}: {(str(e).splitlines() or [''])[0][:80]})")
  if not isinstance(s, dict):
    _refuse(run_dir, name, "holds no JSON object")
  bad = next((k for k in ("success_rate", "episode_return") if not is_number(s.get(k))), None)
  if bad:
    _refuse(run_dir, name, f"has no number {bad}")
  return s


def summary_table(runs: Runs, last_frac: float = 0.25) -> list[dict]:
  """One row per setting: seeds, final episode return (`tail_mean` over the last `last_frac` of each run's
  env steps, then mean and std over seeds), final alpha_mean and success_rate (the same window), and the
  evaluation's figures where eval/summary.json exists. alpha_mean is the per-episode episode_alpha_mean where
  the run logs it, else the older per-iteration alpha_mean; None where no run of the setting is paid by alpha
  (pays_alpha)."""
  rows = []
  for label, members in _groups(runs).items():
    finals = {k: [] for k in ("episode_return", "alpha_mean", "success_rate")}
    evals = {k: [] for k in ("eval_success_rate", "eval_episode_return")}
    env_steps = None
    for run in members:
      m = read_metrics(run, ("env_steps",))
      env_steps = int(m["env_steps"][-1]) if env_steps is None else env_steps
      for k in finals:
        col = "episode_alpha_mean" if k == "alpha_mean" and "episode_alpha_mean" in m else k
        finals[k].append(tail_mean(m, col, last_frac))
      if os.path.isfile(os.path.join(run, "eval", "summary.json")):
        s = read_summary(run)
        evals["eval_success_rate"].append(s["success_rate"])
        evals["eval_episode_return"].append(s["episode_return"])
    row = {"setting": label, "runs": len(members), "env_steps": env_steps}
    row["return"] = float(np.nanmean(finals["episode_return"]))
    row["return_std"] = float(np.nanstd(finals["episode_return"]))
    paid = [a for a, run in zip(finals["alpha_mean"], members) if pays_alpha(run)]
    row["alpha_mean"] = float(np.nanmean(paid)) if paid else None
    row["success_rate"] = float(np.nanmean(finals["success_rate"]))
    row |= {k: float(np.mean(v)) if v else None for k, v in evals.items()}
    rows.append(row)
  return rows


def format_table(rows: list[dict]) -> str:
  """summary_table's rows as a Markdown table."""
  keys = list(rows[0])
  fmt = lambda v: "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
  lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
  lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
  return "\n".join(lines)


class _Parser(argparse.ArgumentParser):
  """argparse with its errors as one line, as the other entry points give them (--help keeps the usage text)."""

  def error(self, message):
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def figures(runs: list[str], groups: Runs, band: str = "minmax") -> dict[str, Figure]:
  """The CLI's figures by file name, drawn in memory: return and alpha over training, and what the runs hold of
  the evaluation's alpha and of sub-task weights."""
  drawn = {"return.png": plot_return(groups, band=band), "alpha_training.png": plot_alpha_training(groups)}
  if any(has_alpha_trace(r) for r in runs):
    drawn |= {"alpha_eval.png": plot_alpha_eval(groups), "alpha_eval_mean.png": plot_alpha_eval_mean(groups)}
  if any(len(weight_names(r)) > 2 for r in runs):  # more than alpha and 1 - alpha: a line per sub-task
    drawn["weights_training.png"] = plot_weights_training(groups)
    if any(has_weights_mean(r) for r in runs):
      drawn["weights_eval_mean.png"] = plot_weights_eval_mean(groups)
  return drawn


def main(argv: list[str] | None = None) -> int:
  parser = _Parser(prog="python -m hrl_mjx.plots", description=__doc__.split("\n\n")[0])
  parser.add_argument("runs", nargs="+", metavar="RUN_DIR",
                      help="run folders (seeds of one setting), or multirun folders of runs (one setting each)")
  parser.add_argument("--out", help="folder for the PNGs (default: FIRST_RUN_DIR/plots)")
  parser.add_argument("--band", choices=BANDS, default="minmax", help="band over seeds: min/max or mean +- std")
  parser.add_argument("--compare", action="store_true", help="one line per run, labelled by the settings that differ")
  args = parser.parse_args(argv)
  try:
    runs = expand_runs(args.runs)
  except (OSError, ValueError) as e:
    print(f"error: RUN_DIR {e}", file=sys.stderr)
    return 2
  out = args.out or os.path.join(args.runs[0], "plots")
  # Every input is read and every figure drawn before the first file is written: bad input leaves the disk as it was.
  try:
    check_out_dir("--out", out)
    for run in runs:
      if os.path.isfile(os.path.join(run, "config.yaml")):
        read_config(run, "RUN_DIR")  # pays_alpha and the labels read it
    if args.compare:
      groups = dict(zip(config_labels(runs), runs))
    elif len(args.runs) > 1 and not any(os.path.isfile(os.path.join(r, "metrics.csv")) for r in args.runs):
      groups = dict(zip(folder_labels(args.runs), args.runs))  # several multirun folders: several settings
    else:
      groups = runs
    drawn = figures(runs, groups, args.band)
    table = format_table(summary_table(groups))
  except (UsageError, OSError) as e:  # OSError: a file that cannot be read
    print(f"error: {e}", file=sys.stderr)
    return 2
  for name, fig in drawn.items():
    save(fig, os.path.join(out, name))
  print(table)
  print("wrote " + ", ".join(os.path.join(out, name) for name in drawn))
  return 0


if __name__ == "__main__":
  sys.exit(main())
