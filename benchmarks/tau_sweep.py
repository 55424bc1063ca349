"""The paper's experiments (section 5.2) and the flat baselines, several seeds each: one summary table.

    python benchmarks/tau_sweep.py --quick                        # CPU, tiny: minutes
    python benchmarks/tau_sweep.py --seeds 4                      # the paper's budget: 2M steps, 500-step episodes
    python benchmarks/tau_sweep.py --seeds 4 --steps 20000000     # the long budget
    python3 benchmarks/tau_sweep.py --seeds 3 --parallel 4        # GPU: four cells at once share the card
    python benchmarks/tau_sweep.py --seeds 3 --rollout 80 --no-baselines   # the fair tau comparison: 80-step rollouts at every tau
    python3 benchmarks/tau_sweep.py --steps 20000000 --chunk-steps 2000000 --out O   # run again to continue a cut sweep
    python3 benchmarks/tau_sweep.py --seeds 4 --out O --restart   # O's cells trained again, at other settings
    python benchmarks/tau_sweep.py --summarize A B --out C        # one table over the seeds in sweeps A and B
    python3 benchmarks/tau_sweep.py --seeds 3 --merge-bias --no-baselines   # GPU: exp1 and exp2 of a tau as one program

Cells: experiment 1 (plain alpha) and experiment 2 (biased alpha, b = 0.5, N = 100) at every tau, and
the baselines once (flat PPO on the task reward, on a fixed blend alpha = 0.5 and on a linear
schedule alpha from 1 to 0; Klimek et al.'s two frozen skills under a hard-choice manager, its skills
pre-trained first as two more flat cells), all at the same budget and seeds. The seeds of one cell train in one
jitted computation (`jax.vmap` of `Trainer.train` over PRNG keys); every cell runs in a fresh
process (with --merge-bias, exp1 and exp2 at one tau share one: they differ only in the bias, which is
data of the state), so compile caches and device memory do not leak between taus; its output goes to OUT/logs/,
and the console gets each running cell's progress bar every 30 s.

Each seed is written as a run folder (config.yaml, metrics.csv, checkpoints/latest, eval/summary.json,
eval/alpha_trace.csv) under OUT/<cell>/<seed>, so `python -m hrl_mjx.plots OUT/<cell>` and the
notebooks read it like any run. The summary goes to OUT/summary.json and, for a whole grid (no --only),
to benchmarks/results/tau_sweep_<platform>.json.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
from common import (QUICK_HELP, ArgumentParser, check_out_folder, fill_sizes, integer, refuse, report,  # noqa: E402
                    sizes_help)

EXPERIMENTS = {"exp1": ["experiment=paper_exp1"], "exp2": ["experiment=paper_exp2"]}
BASELINES = {
    "flat_task": ["experiment=flat_task"],
    "flat_blend05": ["mode=flat", "flat_reward=blended", "flat_alpha=0.5"],
    "flat_linear": ["mode=flat", "flat_reward=blended", "flat_alpha_schedule=linear"],
}
# Klimek et al. (paper section 3): two skills pre-trained as flat runs, then frozen under a manager
# that picks one every tau = 8 steps. Seed s of the manager uses the skills of seed s.
# A cell's override value `skill:CELL` stands for the run folder of the same seed of cell CELL of the sweep:
# the cell waits for CELL, and seed s of it gets seed s's folder.
SKILLS = {"klimek_reacher": ["experiment=klimek_reacher"], "klimek_gripper": ["experiment=klimek_gripper"]}
KLIMEK = {"klimek": ["experiment=klimek", "reacher_run=skill:klimek_reacher", "gripper_run=skill:klimek_gripper"]}
SKILL_REF = re.compile(r"skill:([A-Za-z0-9_]+)")


def skill_dir(out: str, cell: str, seed: int) -> str:
  """Where the sweep keeps seed `seed` of cell `cell`: the folder a `skill:CELL` override stands for."""
  return os.path.abspath(os.path.join(out, cell, str(seed)))


def skill_refs(overrides: list[str]) -> list[str]:
  """The cells whose run folders `overrides` name as `skill:CELL`, in order."""
  return list(dict.fromkeys(m for o in overrides for m in SKILL_REF.findall(o.split("=", 1)[-1])))


def with_skills(overrides: list[str], out: str, seed: int) -> list[str]:
  """`overrides` with each `skill:CELL` replaced by the folder of seed `seed` of that cell."""
  return [SKILL_REF.sub(lambda m: skill_dir(out, m.group(1), seed), o) for o in overrides]


QUICK = ["envs=16", "env.episode_length=40", "algo.windows_per_iter=2", "algo.worker_hidden=[32,32]",
         "algo.manager_hidden=[16]", "algo.num_minibatches=2"]
PROGRESS_S = 30.0  # seconds between a cell's progress-bar updates, and between run_cells' relays of them
# Config keys that are data of the TrainState, not of the compiled program: cells that differ only in these
# (exp1 and exp2 at one tau) can train as one vmapped program (--merge-bias).
BIAS_KEYS = ("alpha_bias", "bias_after")
PROGRESS_CHUNKS = 20  # a cell trained without --chunk-steps still runs in about this many scans (its bar's ticks)
FIELDS = ("episode_return", "success_rate", "reached_rate", "grasped_rate", "lifted_rate", "alpha_start", "alpha_end")


def write_metrics_csv(path: str, metrics: dict, per_iter: int) -> int:
  """metrics.csv as hrl_mjx.train writes it, from one seed's per-iteration metrics ({key: [iterations]}):
  iteration, env_steps, episodes (so far), then the other keys. Returns the number of iterations."""
  import numpy as np

  cols = {k: np.asarray(v) for k, v in metrics.items() if k != "episodes"}
  episodes = np.cumsum(np.asarray(metrics["episodes"]))
  with open(path, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["iteration", "env_steps", "episodes", *cols])
    for i in range(len(episodes)):
      w.writerow([i + 1, (i + 1) * per_iter, float(episodes[i]), *(float(cols[k][i]) for k in cols)])
  return len(episodes)


def chunk_sizes(total: int, chunk: int | None) -> list[int]:
  """Iterations per chunk of a run of `total` iterations cut into chunks of at most `chunk` (None: one).
  Where `chunk` does not divide `total`, the largest divisor of `total` down to chunk / 2 is taken (equal
  chunks); failing that, the last chunk is shorter. One compiled program serves them all (chunk_program)."""
  if chunk is None or chunk >= total:
    return [total]
  even = next((c for c in range(chunk, (chunk + 1) // 2 - 1, -1) if total % c == 0), None)
  if even:
    return [even] * (total // even)
  return [chunk] * (total // chunk) + [total % chunk]


def progress_chunk(total: int) -> int:
  """Iterations per scan of a run of `total` iterations given no chunk: the largest divisor of `total` up to
  total / PROGRESS_CHUNKS (1 at least): equal scans, and a progress bar that moves."""
  return max(c for c in range(1, max(1, total // PROGRESS_CHUNKS) + 1) if total % c == 0)


def chunk_program(trainer, iterations: int):
  """The jitted scan that train_in_chunks runs (no host callback in it): program(states, count) trains the
  vmapped `states` `count` iterations (count <= `iterations`, the same for every state), passing the state
  through the scan's other steps (lax.cond: they cost no training), so that one program serves every chunk
  of a run, a shorter last one included. The metrics of the passed steps are zeros: keep the first `count`."""
  import jax
  import jax.numpy as jnp

  def scan(ts, count):
    metrics = jax.eval_shape(trainer.iteration, ts)[1]
    skip = lambda s: (s, jax.tree.map(lambda m: jnp.zeros(m.shape, m.dtype), metrics))  # noqa: E731
    return jax.lax.scan(lambda s, i: jax.lax.cond(i < count, trainer.iteration, skip, s), ts, jnp.arange(iterations))

  return jax.jit(jax.vmap(scan, in_axes=(0, None)))


def train_in_chunks(trainer, states, chunk: int | None = None, partial: str | None = None, on_chunk=None,
                    on_compiled=None):
  """Train vmapped `states` to trainer.cfg.num_iterations in scans of at most `chunk` iterations (None:
  progress_chunk). on_chunk(n), a host function, is called after each scan of n iterations: a progress bar's
  tick from outside the program, since JAX's persistent cache keeps no program with a host callback in it
  (a sweep's next call, or the next process of a cell, loads the scan instead of compiling it again).

  With `partial` (a folder), the states after each chunk and the metrics so far are kept there
  (an orbax checkpoint and metrics.npz), and a later call with the same folder continues from the last
  chunk kept: a run cut by a time limit loses at most one chunk. Returns (states, metrics {key: [seeds,
  iterations]}, compile_s, train_s, the iteration it started from). on_compiled(start iteration) is
  called once the program is compiled, before the first chunk trains (a shorter last chunk runs in it too)."""
  import jax
  import numpy as np

  from hrl_mjx.checkpoint import Checkpointer

  total = trainer.cfg.num_iterations
  ckpt = Checkpointer(partial) if partial else None
  parts, done = [], 0
  if ckpt is not None and ckpt.latest_step() is not None:
    states, done = ckpt.restore(states)
    with np.load(os.path.join(partial, "metrics.npz")) as z:  # written before the checkpoint: it may hold more
      parts = [{k: z[k][:, :done] for k in z.files}]
  chunk = chunk or progress_chunk(total)
  first, sizes = done, chunk_sizes(total, chunk)
  ends = [int(e) for e in np.cumsum(sizes)]
  # From a chunk's end, the rest of the same sizes; from elsewhere (kept at another chunk size), what is left.
  todo = sizes[ends.index(done) + 1:] if done in ends else chunk_sizes(total - done, chunk)
  programs, compile_s, train_s = [], 0.0, 0.0

  def joined():  # the metrics so far, {key: [seeds, iterations]}
    return {k: np.concatenate([np.asarray(p[k]) for p in parts], axis=1) for k in parts[0]}

  def program():  # one for every chunk (chunk_program), compiled ahead of time, timed apart from training
    nonlocal compile_s
    if not programs:
      start = time.perf_counter()
      programs.append(chunk_program(trainer, max(todo)).lower(states, np.int32(0)).compile())
      compile_s += time.perf_counter() - start
      if on_compiled is not None:
        on_compiled(done)
    return programs[0]

  try:
    for n in todo:
      train = program()
      start = time.perf_counter()
      states, metrics = jax.block_until_ready(train(states, np.int32(n)))
      train_s += time.perf_counter() - start
      parts.append({k: v[:, :n] for k, v in jax.device_get(metrics).items()})
      done += n
      if on_chunk is not None:
        on_chunk(n)
      if ckpt is not None:  # also the last: a run cut while it is evaluated is not trained again
        tmp = os.path.join(partial, "metrics.tmp.npz")
        np.savez(tmp, **joined())
        os.replace(tmp, os.path.join(partial, "metrics.npz"))
        ckpt.save(done, states)
  finally:
    if ckpt is not None:
      ckpt.close()
  return states, joined(), compile_s, train_s, first


def cell_settings(out: str, name: str, settings: dict):
  """What OUT/<name> holds for a cell with these settings (overrides, seeds, eval episodes), read only: None
  (nothing: write_settings writes them once every cell has passed), "partial" (the same cell, cut before its
  end: continue it) or its finished row (cell.json). Refuses (one line, exit 2) a folder that holds another
  cell's work, so that a re-run of a sweep continues it and never overwrites it, unless --restart."""
  folder = os.path.join(out, name)
  path = os.path.join(folder, "settings.json")
  if not os.path.exists(path):
    if os.path.isdir(folder) and os.listdir(folder):
      refuse(f"{folder} holds a cell written without settings.json (an earlier version): pass --restart to "
             f"discard it, or another --out")
    return None
  saved = _read_json(path, folder)
  if saved != settings:
    key = next(k for k in sorted(set(saved) | set(settings)) if saved.get(k) != settings.get(k))
    refuse(f"{folder} holds cell {name} with {key}={saved.get(key)!r}, not {settings.get(key)!r}: pass the same "
           f"settings to continue it, --restart to discard the earlier sweep's cells, or another --out")
  if os.path.exists(os.path.join(folder, "cell.json")):
    return _read_json(os.path.join(folder, "cell.json"), folder)
  return "partial"


def _read_json(path: str, folder: str):
  """A cell's JSON file, or a one-line refusal where it does not parse (a hand edit: write_json writes it whole)."""
  try:
    with open(path) as f:
      return json.load(f)
  except (OSError, ValueError) as e:
    refuse(f"{path} cannot be read ({e}): pass --restart to discard the earlier sweep's cells, or another --out")


def write_settings(out: str, name: str, settings: dict) -> None:
  """OUT/<name>/settings.json: what a later run of the sweep must pass to continue the cell (cell_settings)."""
  os.makedirs(os.path.join(out, name), exist_ok=True)
  write_json(os.path.join(out, name, "settings.json"), settings)


def write_json(path: str, value) -> None:
  """`value` as JSON at `path`, whole or not at all (a temporary file renamed): a kill leaves no half file."""
  with open(path + ".tmp", "w") as f:
    json.dump(value, f, indent=1)
  os.replace(path + ".tmp", path)


def discard(out: str, names: list[str]) -> None:
  """--restart: remove the cells `names` of an earlier sweep in `out` (their folders and logs) and its summary.json;
  the folder's other cells (the skills of an earlier sweep, say) stay."""
  gone = [n for n in names if os.path.lexists(os.path.join(out, n))]
  for name in gone:
    shutil.rmtree(os.path.join(out, name))
  logs = os.path.join(out, "logs")
  for log in os.listdir(logs) if os.path.isdir(logs) else []:
    if set(log.rsplit(".", 1)[0].split("+")) & set(names):
      os.remove(os.path.join(logs, log))
  if os.path.exists(os.path.join(out, "summary.json")):
    os.remove(os.path.join(out, "summary.json"))
  if gone:
    print(f"--restart: discarded {', '.join(gone)} of the earlier sweep in {out}", flush=True)


def cell_config(name: str, overrides: list[str], build: bool = True):
  """Cell `name`'s composed config, and with `build` its (TrainConfig, task config) too: (cfg, builds). Refuses
  (one line naming the cell, the key, the value and what is allowed; exit 2) where either refuses, or where the
  cell would train no iteration. A `skill:CELL` value must be replaced first (with_skills)."""
  from hrl_mjx.cli import UsageError
  from hrl_mjx.train import build_configs, compose

  try:
    cfg = compose(overrides)
    if not build:
      return cfg
    train_cfg, env_cfg = build_configs(cfg)
  except UsageError as e:
    refuse(f"cell {name}: {_unknown_key(overrides) or e}")
  if train_cfg.num_iterations < 1:
    refuse(f"cell {name}: total_steps={train_cfg.total_steps} is invalid: must be an integer > 0 (a cell trains "
           f"one iteration at least)")
  return cfg, (train_cfg, env_cfg)


def _unknown_key(overrides: list[str]) -> str | None:
  """hrl_mjx.cli.unknown_override's one line (the keys allowed) for a misspelt key among `overrides`, else None:
  Hydra's own message names the key but not what is allowed."""
  from hrl_mjx.cli import UsageError, unknown_override
  from hrl_mjx.train import compose

  groups = [o for o in overrides if o.split("=", 1)[0].lstrip("+") in ("task", "experiment", "env", "algo")]
  try:
    return unknown_override(compose(groups), overrides)
  except UsageError:
    return None


def merge_refusal(names: list[str], builds: list) -> str | None:
  """Why cells `names` (their builds (train, env) configs) cannot train as one program, or None."""
  for name, b in zip(names[1:], builds[1:]):
    key = program_difference(builds[0], b)
    if key is not None:
      return (f"cells {names[0]} and {name} cannot train as one program: they differ in {key} "
              f"(allowed to differ: {', '.join(BIAS_KEYS)})")
  return None


def check_cells(groups: list[list[tuple[str, list[str]]]], out: str, seeds: range) -> None:
  """Build every cell's config (each `skill:CELL` as the folder it stands for) and refuse (one line, exit 2) the
  first that does not build or a merged group that would not be one program: the whole sweep is checked before
  its first cell starts. A cell whose skills are no cell of the sweep (an earlier sweep's) gets them checked too,
  for each seed; a cell of the sweep is trained before them, so its folder is not there to check yet."""
  from hrl_mjx.cli import UsageError
  from hrl_mjx.runs import check_skills

  names = {name for group in groups for name, _ in group}
  for group in groups:
    builds = [cell_config(name, with_skills(o, out, seeds[0]))[1] for name, o in group]
    message = merge_refusal([n for n, _ in group], builds)
    if message:
      refuse(message)
    for name, o in group:
      if skill_refs(o) and not set(skill_refs(o)) & names:
        for s in seeds:
          try:
            check_skills(*cell_config(name, with_skills(o, out, s))[1])
          except UsageError as e:
            refuse(f"cell {name} (seed {s}) needs the runs of {', '.join(skill_refs(o))}, which this run does not "
                   f"train: {e}")


def run_cell(name: str, overrides: list[str], seeds: int, eval_episodes: int, out: str, first_seed: int = 0,
             chunk_steps: int | None = None) -> dict:
  """run_group of one cell: its row."""
  return run_group([(name, overrides)], seeds, eval_episodes, out, first_seed, chunk_steps)[0]


def program_difference(a, b) -> str | None:
  """The first config key (TrainConfig or GraspConfig field) in which the builds `a` and `b` ((train, env)
  configs) differ, other than BIAS_KEYS, which are data of the state: None where they compile to one program."""
  (ta, ea), (tb, eb) = a, b
  tb = dataclasses.replace(tb, **{k: getattr(ta, k) for k in BIAS_KEYS})
  for prefix, x, y in (("", ta, tb), ("env.", ea, eb)):
    for f in dataclasses.fields(x):
      if getattr(x, f.name) != getattr(y, f.name):
        return prefix + f.name
  return None


def with_bias(state, train_cfg):
  """`state` (a TrainState) with the bias (BIAS_KEYS) of `train_cfg`: a run of another cell under this program."""
  import jax.numpy as jnp

  return state.replace(**{k: jnp.asarray(getattr(train_cfg, k), getattr(state, k).dtype) for k in BIAS_KEYS})


def run_group(members: list[tuple[str, list[str]]], seeds: int, eval_episodes: int, out: str, first_seed: int = 0,
              chunk_steps: int | None = None) -> list[dict]:
  """Train seeds first_seed .. first_seed + seeds - 1 of each member cell (name, overrides) in one vmapped
  computation, evaluate each, write run folders; one row per member. Several members must compile to one
  program (they may differ only in BIAS_KEYS: exp1 and exp2 at one tau), else it exits with one line naming
  the key. A merged member trains as it would alone to float rounding, not bit for bit: a batch of more runs
  rounds its matrix products otherwise (as --seeds does). With `chunk_steps` (env steps per seed) the training
  runs in chunks kept in OUT/<first member>/partial (train_in_chunks), which a later call continues; it is
  removed once every member is written."""
  import jax
  import numpy as np
  from omegaconf import OmegaConf

  from hrl_mjx import tasks
  from hrl_mjx.checkpoint import Checkpointer
  from hrl_mjx.evaluate import summarize, weight_summary, write_eval
  from hrl_mjx.rollout import blended_subtasks
  from hrl_mjx.runs import frozen_worker
  from hrl_mjx.train import build_configs, compose, enable_compilation_cache
  from hrl_mjx.trainer import make_trainer
  from tqdm.auto import tqdm

  enable_compilation_cache()
  names = [name for name, _ in members]
  ids = range(first_seed, first_seed + seeds)
  # Seed s of a cell with skills (skill:CELL) gets the skills of seed s; the first seed's give the structure.
  seed_cfgs = [[compose(with_skills(o, out, s)) for s in ids] for _, o in members]
  cfgs = [c[0] for c in seed_cfgs]
  builds = [build_configs(c) for c in cfgs]
  if merge_refusal(names, builds):
    refuse(merge_refusal(names, builds))
  train_cfg, env_cfg = builds[0]
  make_env = tasks.get(cfgs[0].get("task") or "grasp").make_env
  env = make_env(env_cfg)
  worker = frozen_worker(train_cfg, env.subtask_names)  # a Klimek cell's skills (the first seed's), else None
  trainer = make_trainer(env, train_cfg, worker=worker)
  # One seed at a time: a vmapped init runs batched QRs (the orthogonal initialiser) whose LAPACK kernels,
  # on a 2-core CPU, each waited on XLA's thread pool for chunks only the other could run, and hung (gdb).
  init = trainer.init  # outside jit: its costly part (trainer.start) is one program for exp1 and exp2

  stack = lambda trees: jax.tree.map(lambda *x: jax.numpy.stack(x), *trees)  # noqa: E731
  # seed s = the CLI's seed=s; each member's own bias (data of the state); member-major: [members * seeds]
  states = stack([with_bias(init(jax.random.PRNGKey(s)), tc) for tc, _ in builds for s in ids])
  if train_cfg.frozen_skills:  # each seed's own skills' params, in the first seed's structure
    skills = [frozen_worker(build_configs(c)[0]).init(None) for per_seed in seed_cfgs for c in per_seed]
    states = states.replace(worker_params=stack(skills))
  per_iter, runs = train_cfg.steps_per_iter, seeds * len(members)
  # stderr (OUT/logs/<cell>.err) gets a progress bar, whose latest line run_cells relays to the console.
  bar = tqdm(total=train_cfg.num_iterations * per_iter * runs, unit="step", unit_scale=True, mininterval=PROGRESS_S,
             desc=f"{'+'.join(names)} (seed{'s' if seeds > 1 else ''} {', '.join(map(str, ids))})", file=sys.stderr)

  def tick(n):  # after each scan of n iterations of all seeds
    bar.update(n * per_iter * runs)

  def compiled(done):  # its clock (rate, time left) from here: the compile is not training, nor are resumed steps
    bar.reset()
    bar.initial = bar.n = bar.last_print_n = done * per_iter * runs  # as tqdm(initial=): out of the rate
    bar.refresh()

  chunk = None if chunk_steps is None else max(1, chunk_steps // per_iter)
  partial = os.path.join(out, names[0], "partial") if chunk else None
  states, metrics, compile_s, train_s, first = train_in_chunks(trainer, states, chunk, partial, tick, compiled)
  bar.close()
  # Every cell is evaluated from the paper's home starts, also the gripper skill trained near the object.
  starts = {k: 0.0 for k in ("near_start", "held_start") if getattr(env_cfg, k, 0.0) != 0.0}
  home = make_trainer(make_env(dataclasses.replace(env_cfg, **starts)), train_cfg, worker=worker) if starts else trainer
  evaluate = jax.jit(jax.vmap(lambda s, k: home.evaluate(s, k, eval_episodes)[0]))
  eval_keys = jax.numpy.stack([jax.random.fold_in(jax.random.PRNGKey(12345), s) for _ in members for s in ids])  # by seed alone
  wb = jax.device_get(evaluate(states, eval_keys))
  metrics = jax.device_get(metrics)
  trained = (train_cfg.num_iterations - first) * per_iter * runs  # by this process
  subtasks = blended_subtasks(trainer.env, train_cfg)  # the names of the weights a row reports, if any
  rows = []
  for j, name in enumerate(names):
    seed_rows = []
    for i, s in enumerate(ids):
      k = j * seeds + i
      folder = os.path.join(out, name, str(s))
      os.makedirs(folder, exist_ok=True)
      own = {"seed": s, "run_dir": folder}  # and seed s's skills, where it has them
      OmegaConf.save(OmegaConf.merge(seed_cfgs[j][i], own), os.path.join(folder, "config.yaml"))
      iters = write_metrics_csv(os.path.join(folder, "metrics.csv"), {m: v[k] for m, v in metrics.items()}, per_iter)
      ckpt = Checkpointer(folder)  # the final state: `python -m hrl_mjx.render run_dir=<folder>` reads it
      ckpt.save(iters, jax.tree.map(lambda x, k=k: x[k], states))
      ckpt.close()
      wb_s = jax.tree.map(lambda x, k=k: x[k], wb)
      summary = {"run_dir": os.path.abspath(folder), "step": iters * per_iter} | summarize(wb_s, trainer.env.enclosed_width)
      if subtasks and len(subtasks) > 2:
        summary |= weight_summary(np.asarray(wb_s.weights), subtasks)
      write_eval(folder, summary, np.asarray(wb_s.alpha), weights=np.asarray(wb_s.weights), names=subtasks)
      seed_rows.append(summary)
    row = {"cell": name, "tau": train_cfg.tau, "mode": train_cfg.mode, "seeds": seeds, "first_seed": first_seed,
           "env_steps": train_cfg.num_iterations * per_iter}
    for f in FIELDS:
      vals = np.array([r[f] for r in seed_rows])
      row[f] = round(float(vals.mean()), 3)
      row[f + "_sd"] = round(float(vals.std()), 3)
    for when in ("weights_start", "weights_end") if "weights_start" in seed_rows[0] else ():  # over K > 2 sub-tasks
      row[when] = {n: round(float(np.mean([r[when][n] for r in seed_rows])), 3) for n in subtasks}
    # With several members, the times and the rate are the whole program's: all members' steps.
    row |= {"compile_s": round(compile_s, 1), "train_s": round(train_s, 1),
            "steps_per_s": round(trained / train_s, 1) if train_s else None}
    if len(names) > 1:
      row["merged_with"] = [n for n in names if n != name]
    if first:  # continued from a kept chunk: its times and rate are this process's alone
      row["continued_from_steps"] = first * per_iter
    rows.append(row)
  for row in rows:  # together at the end: the members finish as one
    write_json(os.path.join(out, row["cell"], "cell.json"), row)
  if partial:
    shutil.rmtree(partial, ignore_errors=True)
  return rows


def merged_groups(cells: list[tuple[str, list[str]]], merge: bool) -> list[list[tuple[str, list[str]]]]:
  """The processes of a sweep, each a list of cells: with `merge`, exp1_tauT and exp2_tauT (both among `cells`)
  in one, at exp1_tauT's place; every other cell alone."""
  names = [name for name, _ in cells]

  def partner(name):
    return f"exp2_{name[5:]}" if name.startswith("exp1_") else None

  groups, taken = [], set()
  for name, o in cells:
    if name in taken:
      continue
    group = [(name, o)]
    if merge and partner(name) in names:
      group.append(cells[names.index(partner(name))])
    taken |= {n for n, _ in group}
    groups.append(group)
  return groups


def run_cells(cells: list[tuple[str, list[str]]], extra: list[str], seeds: int, eval_episodes: int,
              out: str, parallel: int = 1, first_seed: int = 0, command=None, chunk_steps: int | None = None,
              merge: bool = False, restart: bool = False) -> list[dict]:
  """run_group for each group of merged_groups (cells (name, overrides + extra)), each in a fresh process, up to
  `parallel` at once (the Klimek manager after its skills); their summary rows, in the order of `cells`. With
  parallel > 1 each process gets 0.9 / parallel of the GPU's memory (unless XLA_PYTHON_CLIENT_MEM_FRACTION is
  set) and the cells share the card, so their steps/s are not figures. `command(members)` gives a process's
  argv for its cells [(name, overrides)] (default: this script's --cell, once per member, whose configs are all
  built first: check_cells); its last line of stdout is its rows, as a JSON list (or one row).

  Everything is checked before the first cell starts or anything is written: the configs, then what --out holds.
  A sweep cut short continues where it stopped when run again with the same --out and settings (merge included):
  its finished cells are kept (cell_settings), and a cell trained in chunks goes on from its last chunk. Other
  settings are refused, unless `restart`, which discards the earlier cells of these names first (discard).
  No cell outlives this call, however it ends (dies_with_parent, _Scheduler.kill)."""
  cells = [(name, overrides + extra) for name, overrides in cells]
  groups, names = merged_groups(cells, merge), [name for name, _ in cells]
  ids = range(first_seed, first_seed + seeds)
  if command is None:
    check_cells(groups, out, ids)
  settings = {}
  for group in groups:
    for name, overrides in group:
      settings[name] = {"overrides": overrides, "seeds": seeds, "first_seed": first_seed, "eval_episodes": eval_episodes}
      if len(group) > 1:
        settings[name]["merged_with"] = [n for n, _ in group if n != name]
  if not restart:
    if os.path.exists(os.path.join(out, "summary.json")):
      refuse(f"--out {out} already holds a finished sweep (summary.json): pass --restart to discard its cells, "
             f"or another --out")
    found = {name: cell_settings(out, name, settings[name]) for name in names}  # reads only
  else:
    discard(out, names)  # only now: every input has passed
    found = dict.fromkeys(names)
  kept = {name: row for name, row in found.items() if isinstance(row, dict)}
  for name in names:
    if found[name] is None:
      write_settings(out, name, settings[name])
    elif name in kept:
      print(f"kept {name}: finished in an earlier run ({os.path.join(out, name, 'cell.json')})", flush=True)
  chunking = [] if chunk_steps is None else ["--chunk-steps", str(chunk_steps)]
  command = command or (lambda members: [
      sys.executable, os.path.abspath(__file__), *[a for name, o in members for a in ("--cell", name, json.dumps(o))],
      "--seeds", str(seeds), "--first-seed", str(first_seed), "--eval-episodes", str(eval_episodes), "--out", out, *chunking])
  env = dict(os.environ)
  if parallel > 1:
    env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / parallel:.2f}")
  # A member finished and the other not (a process stopped between their cell.json): the other alone, from its start.
  units = [[c for c in g if c[0] not in kept] for g in groups]
  units = [u for u in units if u]
  waits = {_unit_name(u): [s for _, o in u for s in skill_refs(o) if s in names] for u in units}
  sweep = _Scheduler(command, waits, parallel, out, env)
  sweep.rows.update(kept)

  def stop(signum, _):  # sys.exit runs the finally below
    sys.exit(f"error: stopped by {signal.Signals(signum).name}: the same command continues the sweep "
             f"(its finished cells are kept)")

  previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
  try:
    sweep.run(units)
  finally:
    sweep.kill()  # no cell outlives the sweep
    for sig, handler in previous.items():
      signal.signal(sig, handler)
  if sweep.failed:
    sys.exit(f"error: cells {', '.join(sweep.failed)} did not finish (the others' cell.json are under {out})")
  return [sweep.rows[name] for name in names]


# `python -c DIE_WITH_PARENT PARENT_PID ARGV...`: Linux's parent-death signal (prctl PR_SET_PDEATHSIG, which exec
# keeps), then exec ARGV: the process gets SIGKILL once the thread that started it ends, however the sweep ends
# (kill -9 skips its finally); a sweep that ended before the prctl took hold is no longer its parent: exit at once.
# A launcher rather than Popen's preexec_fn, which may deadlock in a process with threads (JAX's).
DIE_WITH_PARENT = ("import ctypes, os, signal, sys; ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL); "
                   "os.getppid() == int(sys.argv[1]) or os._exit(1); os.execvp(sys.argv[2], sys.argv[2:])")


def dies_with_parent(argv: list[str]) -> list[str]:
  """`argv` run so that it gets SIGKILL when this process ends (Linux; elsewhere `argv` as it is)."""
  if not sys.platform.startswith("linux"):
    return list(argv)
  return [sys.executable, "-c", DIE_WITH_PARENT, str(os.getpid()), *argv]


class _Scheduler:
  """run_cells' processes, one per unit (a list of cells (name, overrides), named by its cells' names joined
  with '+'): `running` ({unit name: (process, log paths, cell names)}), the rows of the cells that ended well
  ({cell name: row}) and the names of the cells that failed or could not start."""

  def __init__(self, command, waits, parallel, out, env):
    self.command, self.waits, self.parallel, self.out, self.env = command, waits, parallel, out, env
    self.running, self.rows, self.failed, self.finished = {}, {}, [], 0
    self.relay_s, self.relayed, self.last_relay = PROGRESS_S, {}, time.monotonic()

  def run(self, units):
    """Start what is ready, collect what ended, until nothing is pending or running."""
    pending, total = list(units), len(units)
    while pending or self.running:
      ready = [u for u in pending if all(s in self.rows for s in self.waits[_unit_name(u)])]
      while ready and len(self.running) < self.parallel:
        unit = ready.pop(0)
        pending.remove(unit)
        for name, overrides in unit:
          print(f"[{total - len(pending)}/{total}] {name}: {' '.join(overrides)}", flush=True)
        self.start(unit)
      if not self.running:  # what is left waits on a cell that failed
        self.failed += [name for u in pending for name, _ in u]
        return
      time.sleep(0.2)
      for name in [n for n, (proc, *_) in self.running.items() if proc.poll() is not None]:
        self.collect(name, total)
      if time.monotonic() - self.last_relay >= self.relay_s:
        self.relay()

  def relay(self):
    """Print each running unit's latest stderr line (its progress bar, which tqdm redraws with \\r) if new."""
    self.last_relay = time.monotonic()
    for name, (_, logs, _) in self.running.items():
      with open(logs[1], "rb") as e:
        e.seek(max(0, os.path.getsize(logs[1]) - 4096))
        lines = [x.strip() for x in e.read().decode(errors="replace").replace("\r", "\n").split("\n")]
      line = next((x for x in reversed(lines) if x), "")
      if line and line != self.relayed.get(name):
        self.relayed[name] = line
        print(f"  {name}: {line}", flush=True)

  def start(self, unit):
    name = _unit_name(unit)
    logs = [os.path.join(self.out, "logs", f"{name}.{ext}") for ext in ("out", "err")]  # files: a pipe could fill
    os.makedirs(os.path.dirname(logs[0]), exist_ok=True)
    with open(logs[0], "w") as o, open(logs[1], "w") as e:
      # Its own process group, which kill() ends whole: the cell and what it started (XLA's ptxas, say).
      proc = subprocess.Popen(dies_with_parent(self.command(unit)), stdin=subprocess.DEVNULL, stdout=o, stderr=e,
                              text=True, env=self.env, process_group=0)
    self.running[name] = (proc, logs, [n for n, _ in unit])

  def collect(self, name, total):
    proc, logs, cells = self.running.pop(name)
    with open(logs[0]) as o, open(logs[1]) as e:
      stdout, stderr = o.read(), e.read()
    if proc.returncode != 0:
      print(f"error: {name} failed (exit {proc.returncode}):\n{stderr[-3000:]}", file=sys.stderr, flush=True)
      self.failed += cells
      return
    rows = json.loads(stdout.strip().splitlines()[-1])
    self.rows.update(zip(cells, rows if isinstance(rows, list) else [rows]))
    self.finished += 1
    print(f"done {name} ({self.finished}/{total})", flush=True)

  def kill(self):
    """SIGKILL to each running unit's process group (its cell and what the cell started), then reap the cells."""
    for proc, *_ in self.running.values():
      try:
        os.killpg(proc.pid, signal.SIGKILL)  # the group's id is the cell's pid, held until the cell is reaped
      except OSError:
        proc.kill()
    for proc, *_ in self.running.values():
      proc.wait()


def _unit_name(unit) -> str:
  return "+".join(name for name, _ in unit)


def summarize_folders(dirs: list[str], last_frac: float = 0.25) -> list[dict]:
  """One row per cell over every seed folder DIR/<cell>/<seed> (with eval/summary.json) of all `dirs`, in
  the order first met: the mean and sd over seeds of FIELDS, of the hand-object distance at the end of the
  evaluation episodes, and of the training return (metrics.csv's episode_return over the last `last_frac`
  of the run's env steps, hrl_mjx.plots.tail_mean: the same window at 2M and at 20M steps). A seed found
  in two dirs is refused: the table would count it twice. The alpha fields are None for a cell whose runs
  no alpha pays (hrl_mjx.plots.pays_alpha)."""
  import numpy as np

  from hrl_mjx.plots import pays_alpha, read_metrics, tail_mean

  seeds: dict[str, dict[int, str]] = {}
  for d in dirs:
    if not os.path.isdir(d):
      refuse(f"--summarize {d!r} is not a folder")
    for cell in sorted(os.listdir(d)):
      for seed in sorted(os.listdir(os.path.join(d, cell))) if os.path.isdir(os.path.join(d, cell)) else []:
        folder = os.path.join(d, cell, seed)
        if not (seed.isdigit() and os.path.isfile(os.path.join(folder, "eval", "summary.json"))):
          continue
        if int(seed) in seeds.setdefault(cell, {}):
          refuse(f"--summarize: seed {seed} of {cell} is in {seeds[cell][int(seed)]} and {folder}")
        seeds[cell][int(seed)] = folder
  if not seeds:
    refuse(f"--summarize: no DIR/<cell>/<seed>/eval/summary.json under {', '.join(dirs)}")
  rows = []
  for cell, found in seeds.items():
    evals, train = [], []
    for seed in sorted(found):
      with open(os.path.join(found[seed], "eval", "summary.json")) as f:
        evals.append(json.load(f))
      train.append(tail_mean(read_metrics(found[seed]), "episode_return", last_frac))
    row = {"cell": cell, "seeds": " ".join(map(str, sorted(found)))}
    for k, vals in [(k, [e[k] for e in evals]) for k in FIELDS + ("final_hand_object_dist",)] + [("train_return", train)]:
      row[k], row[k + "_sd"] = round(float(np.mean(vals)), 3), round(float(np.std(vals)), 3)
    if not any(pays_alpha(found[seed]) for seed in found):
      row.update({k: None for k in ("alpha_start", "alpha_start_sd", "alpha_end", "alpha_end_sd")})
    rows.append(row)
  return rows


def readable(row: dict) -> dict:
  """A summarize_folders row as 'mean +- sd' strings: rates in %, the distance in cm, alpha to 2 decimals
  ('-' where the row has no figure)."""
  def pm(k, scale=1.0, digits=1):
    if row[k] is None:
      return "-"
    return f"{row[k] * scale:.{digits}f} +- {row[k + '_sd'] * scale:.{digits}f}"
  return {"cell": row["cell"], "seeds": row["seeds"], "eval return": pm("episode_return"),
          "hand-object cm": pm("final_hand_object_dist", 100),
          **{k.split("_")[0]: pm(k, 100) for k in ("reached_rate", "grasped_rate", "lifted_rate", "success_rate")},
          "alpha start": pm("alpha_start", digits=2), "alpha end": pm("alpha_end", digits=2),
          "train return": pm("train_return")}


def with_rollout(cells: list[tuple[str, list[str]]], rollout: int, extra: list[str]) -> list[tuple[str, list[str]]]:
  """Each cell with algo.windows_per_iter = rollout / its tau (its config's with `extra`, the overrides every cell
  gets), so that its rollout is `rollout` env steps. Refuses (one line, exit 2), before anything runs, where a
  cell's tau does not divide it or `extra` sets algo.windows_per_iter too."""
  import math

  if any(o.split("=", 1)[0].lstrip("+") == "algo.windows_per_iter" for o in extra):
    refuse("--rollout and algo.windows_per_iter both set the rollout: pass one of them")
  taus = {name: int(cell_config(name, o + extra, build=False).tau) for name, o in cells}
  step = math.lcm(*taus.values())
  for name, tau in taus.items():
    if rollout % tau:
      refuse(f"--rollout {rollout} is not a multiple of cell {name}'s tau ({tau}): allowed are multiples of "
             f"{step} ({step}, {2 * step}, ...) for these cells")
  return [(name, o + [f"algo.windows_per_iter={rollout // taus[name]}"]) for name, o in cells]


def report_cells(name: str, rows: list[dict], out: str, whole: bool, quick: bool = False, **meta) -> str:
  """A table of run_cells' rows (each with its train_incl_compile_s) to OUT/summary.json, and for a whole table
  (`whole`: no --quick, no --only) also to benchmarks/results/<name>_<platform>.json: a part does not replace it."""
  for r in rows:
    r["train_incl_compile_s"] = round(r["compile_s"] + r["train_s"], 1)
  path = report(name, rows, os.path.join(out, "summary.json"), quick=quick, **meta)
  if whole:
    report(name, rows, None, **meta)
  return path


def check_seeds(args) -> None:
  """Refuse (one line, exit 2) seeds past what jax.random.PRNGKey takes: the last, first-seed + seeds - 1."""
  last = args.first_seed + args.seeds - 1
  if last >= 2**63:
    refuse(f"--first-seed {args.first_seed} --seeds {args.seeds}: the last seed, {last}, is above 2**63 - 1 "
           f"(what jax.random.PRNGKey takes)")


def sweep_flags(p: argparse.ArgumentParser, out: str, full: dict, quick: dict) -> None:
  """The flags of every script built on run_cells (tau_sweep, solve, pick_place), checked as argparse parses them.
  --seeds and --eval-episodes default to None: fill_sizes(args, full, quick) gives them their size."""
  from hrl_mjx.evaluate import MAX_EPISODES

  p.add_argument("--seeds", type=integer(1),
                 help=f"seeds per cell, trained at once in one program ({sizes_help(full, quick, 'seeds')})")
  p.add_argument("--first-seed", type=integer(0), default=0, help="seeds are first-seed .. first-seed + seeds - 1")
  p.add_argument("--eval-episodes", type=integer(1, MAX_EPISODES),
                 help=f"deterministic evaluation episodes per seed ({sizes_help(full, quick, 'eval_episodes')})")
  p.add_argument("--quick", action="store_true", help=QUICK_HELP)
  p.add_argument("--out", default=out, help="the sweep's folder (default %(default)s): the same command run again "
                 "continues it")
  p.add_argument("--restart", action="store_true", help="discard the cells an earlier run left in --out, once every "
                 "input has passed, and train them again (without it, a run with other settings is refused)")


SIZES = {"taus": [5, 10, 20], "seeds": 3, "steps": 2_000_000, "baseline_tau": 20, "eval_episodes": 256}
QUICK_SIZES = {"taus": [5, 10], "seeds": 2, "steps": 1280, "baseline_tau": 10, "eval_episodes": 8}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--taus", type=integer(1), nargs="+",
                 help=f"the taus of exp1 and exp2 ({sizes_help(SIZES, QUICK_SIZES, 'taus')})")
  p.add_argument("--steps", type=integer(1), help="env steps per seed (paper: 4000 episodes of 500; "
                 f"{sizes_help(SIZES, QUICK_SIZES, 'steps')})")
  p.add_argument("--baseline-tau", type=integer(1), help="window length (rollout = windows * tau) of the flat "
                 f"baselines ({sizes_help(SIZES, QUICK_SIZES, 'baseline_tau')})")
  sweep_flags(p, "runs/tau_sweep", SIZES, QUICK_SIZES)
  p.add_argument("--no-baselines", action="store_true")
  p.add_argument("--only", nargs="+", metavar="CELL", help="run only these cells (names as in the table, e.g. klimek_reacher)")
  p.add_argument("--parallel", type=integer(1), default=1, help="cells run at once, each in its own process (GPU: they share the card)")
  p.add_argument("--rollout", type=integer(1), help="env steps per rollout in every cell: algo.windows_per_iter = ROLLOUT / "
                 "the cell's tau, so that every tau gets as many PPO updates per env step (default: 4 windows)")
  p.add_argument("--chunk-steps", type=integer(1), help="train each cell in chunks of this many env steps per seed, each kept "
                 "in OUT/<cell>/partial: the same command run again continues a sweep cut by a time limit")
  p.add_argument("--summarize", nargs="+", metavar="DIR", help="train nothing: one table over the seed folders "
                 "DIR/<cell>/<seed> of these sweeps' --out folders (seeds of a cell pooled across them), to --out/summary.json")
  p.add_argument("--merge-bias", action="store_true", help="exp1 and exp2 at one tau train in one process as one "
                 "vmapped program (the bias is data of the state, not of the program): twice the envs per program, "
                 "which a GPU steps in little more time than half of them; the pair's steps/s is one figure")
  p.add_argument("--cell", nargs=2, action="append", metavar=("NAME", "OVERRIDES_JSON"), help=argparse.SUPPRESS)
  p.add_argument("overrides", nargs="*", help="extra config overrides for every cell, e.g. envs=1024")
  args = p.parse_args(argv)
  if args.cell:  # one process's cells (spawned below): one, or several that train as one program
    rows = run_group([(name, json.loads(o)) for name, o in args.cell], args.seeds, args.eval_episodes, args.out,
                     args.first_seed, args.chunk_steps)
    print(json.dumps(rows))
    return rows
  check_out_folder(args.out)
  if args.summarize:
    rows = summarize_folders(args.summarize)
    return rows, report("tau_sweep_summary", rows, os.path.join(args.out, "summary.json"),
                        table=[readable(r) for r in rows], folders=args.summarize)
  fill_sizes(args, SIZES, QUICK_SIZES)
  check_seeds(args)
  if len(set(args.taus)) < len(args.taus):
    refuse(f"--taus {' '.join(map(str, args.taus))}: allowed are distinct integers (one cell each)")
  quick = [q for q in QUICK if not (args.rollout and q.startswith("algo.windows_per_iter="))]  # --rollout wins
  extra = (quick if args.quick else []) + args.overrides + [f"total_steps={args.steps}"]
  cells = [(f"{e}_tau{t}", o + [f"tau={t}"]) for t in args.taus for e, o in EXPERIMENTS.items()]
  if not args.no_baselines:
    cells += [(b, o + [f"tau={args.baseline_tau}"]) for b, o in BASELINES.items()]
    cells += list((SKILLS | KLIMEK).items())  # the skills first; tau = 8 and 496-step episodes from their configs
  if args.only:
    unknown = sorted(set(args.only) - {name for name, _ in cells})
    if unknown:
      refuse(f"--only {unknown[0]!r} is not a cell: cells are {', '.join(name for name, _ in cells)}")
    cells = [(name, o) for name, o in cells if name in args.only]
  if args.rollout is not None:
    cells = with_rollout(cells, args.rollout, extra)
  rows = run_cells(cells, extra, args.seeds, args.eval_episodes, args.out, args.parallel, args.first_seed,
                   chunk_steps=args.chunk_steps, merge=args.merge_bias, restart=args.restart)
  meta = {"steps": args.steps, "overrides": args.overrides, "parallel": args.parallel, "rollout": args.rollout,
          "merge_bias": args.merge_bias}
  path = report("tau_sweep", rows, os.path.join(args.out, "summary.json"), quick=args.quick, **meta)
  if not (args.quick or args.only):  # a part of the grid does not replace the whole grid's file
    report("tau_sweep", rows, None, **meta)
  print(f"plots: python -m hrl_mjx.plots {args.out}/<cell> --out DIR")
  return rows, path


if __name__ == "__main__":
  main()
