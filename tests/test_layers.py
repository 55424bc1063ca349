"""The package's layers: imports run one way, core -> app, never back, and with no circle.

The core (tasks, rewards, rollout, networks, PPO, trainer) is what a library user builds on; it must
not pull in Hydra, run folders, checkpoints or the CLI.
"""

import ast
import json
import os
import subprocess
import sys

import hrl_mjx

PACKAGE = os.path.dirname(os.path.abspath(hrl_mjx.__file__))
CORE = ("hrl_mjx", "hrl_mjx.config", "hrl_mjx.rewards", "hrl_mjx.rollout", "hrl_mjx.trainer", "hrl_mjx.distributed",
        "hrl_mjx.skills", "hrl_mjx.brax_compat", "hrl_mjx.agents", "hrl_mjx.agents.networks", "hrl_mjx.agents.ppo", "hrl_mjx.tasks",
        "hrl_mjx.tasks.grasp", "hrl_mjx.tasks.grasp.config", "hrl_mjx.tasks.grasp.env", "hrl_mjx.tasks.grasp.scripted",
        "hrl_mjx.tasks.pick_place", "hrl_mjx.tasks.pick_place.config", "hrl_mjx.tasks.pick_place.env")
APP = ("hrl_mjx.cli", "hrl_mjx.runs", "hrl_mjx.checkpoint", "hrl_mjx.train", "hrl_mjx.evaluate", "hrl_mjx.render",
       "hrl_mjx.plots")


def modules() -> dict[str, str]:
  out = {}
  for root, _, files in os.walk(PACKAGE):
    for f in files:
      if f.endswith(".py"):
        rel = os.path.relpath(os.path.join(root, f), os.path.dirname(PACKAGE))[:-3].replace(os.sep, ".")
        out[rel.removesuffix(".__init__")] = os.path.join(root, f)
  return out


def imports(path: str, name: str, known) -> set[str]:
  """The hrl_mjx modules a module imports anywhere in it (functions included: a lazy import is an import)."""
  found = set()
  package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
  for node in ast.walk(ast.parse(open(path).read())):
    if isinstance(node, ast.Import):
      found |= {a.name for a in node.names}
    elif isinstance(node, ast.ImportFrom):
      base = node.module or ""
      if node.level:
        base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
      found.add(base)
      found |= {f"{base}.{a.name}" for a in node.names}
  return {m for m in found if m in known and m != name}


def graph():
  known = modules()
  return {name: imports(path, name, known) for name, path in known.items()}


def test_every_module_is_placed_in_a_layer():
  assert set(graph()) == set(CORE) | set(APP)


def test_the_core_imports_no_app_module():
  g = graph()
  for name in CORE:
    assert not g[name] & set(APP), f"{name} imports {sorted(g[name] & set(APP))}"


def test_no_import_circle():
  g = graph()
  # A package importing its own submodule (hrl_mjx.tasks -> hrl_mjx.tasks.grasp) is not a circle of layers;
  # every other edge counts.
  state = {}

  def visit(node, path):
    state[node] = "open"
    for nxt in sorted(g[node]):
      if state.get(nxt) == "open":
        cycle = path[path.index(nxt):] + [nxt]
        if not all(b.startswith(a + ".") or a.startswith(b + ".") for a, b in zip(cycle, cycle[1:])):
          raise AssertionError(" -> ".join(cycle))
      elif nxt not in state:
        visit(nxt, path + [nxt])
    state[node] = "done"

  for name in sorted(g):
    if name not in state:
      visit(name, [name])


def loaded_by(modules: str, packages: set[str]) -> list[str]:
  """Which of `packages` a fresh interpreter has loaded once it has imported `modules` (comma-separated)."""
  code = (f"import json, sys, {modules}; "
          f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({sorted(packages)!r}))))")
  proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
  assert proc.returncode == 0, proc.stderr[-2000:]
  return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_the_core_imports_no_hydra():
  core = "hrl_mjx.trainer, hrl_mjx.tasks, hrl_mjx.rollout, hrl_mjx.skills, hrl_mjx.tasks.grasp.env"
  assert loaded_by(core, {"hydra", "omegaconf", "tensorboardX", "orbax"}) == []


def test_training_and_evaluation_need_no_plotting_or_video_extra():
  """matplotlib (the plots extra) and imageio (the render extra's MP4) stay out of train, evaluate and render."""
  app = "hrl_mjx.train, hrl_mjx.evaluate, hrl_mjx.render, hrl_mjx.runs"
  assert loaded_by(app, {"matplotlib", "imageio", "imageio_ffmpeg"}) == []


def test_plots_without_matplotlib_is_one_line_naming_the_extra(tmp_path):
  code = ("import runpy, sys; sys.modules['matplotlib'] = None; sys.argv = ['plots', sys.argv[1]]; "
          "runpy.run_module('hrl_mjx.plots', run_name='__main__')")
  proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=300)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 1 and lines == ['error: hrl_mjx.plots needs matplotlib: pip install "hrl_mjx[plots]"'], proc.stderr
