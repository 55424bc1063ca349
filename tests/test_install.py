"""A user's install: the wheel built from this tree, in a fresh venv, used from a folder outside the checkout.

The venv gets the wheel (no editable link to the checkout) and sees the suite's own dependencies through a
.pth file, so nothing is downloaded but the build backend. Then, from a temporary folder: the CLI's help
and composed config, a tiny training run, evaluate, render and plots. These are the suite's runs of the
evaluate and render commands' success paths and what they print (test_cli and test_render call the same
functions in-process, where their tests share the traced programs).
"""

import glob
import os
import shutil
import subprocess
import sys
import sysconfig

import pytest

from cli_utils import ROOT, STEPS_PER_ITER, TINY


def run(python, *args, cwd):
  proc = subprocess.run([python, *args], cwd=cwd, capture_output=True, text=True, timeout=900)
  assert proc.returncode == 0, f"{' '.join(args)} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
  return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
  root = tmp_path_factory.mktemp("install")
  src = root / "src"  # a copy, so that building writes nothing into the checkout
  src.mkdir()
  for name in ("pyproject.toml", "README.md"):
    shutil.copy(os.path.join(ROOT, name), src / name)
  shutil.copytree(os.path.join(ROOT, "hrl_mjx"), src / "hrl_mjx", ignore=shutil.ignore_patterns("__pycache__"))
  run(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(root / "wheels"), str(src), cwd=root)
  wheel = glob.glob(str(root / "wheels" / "hrl_mjx-*.whl"))[0]
  venv = root / "venv"
  run(sys.executable, "-m", "venv", "--without-pip", str(venv), cwd=root)
  python = str(venv / "bin" / "python")
  purelib = run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=root).stdout.strip()
  with open(os.path.join(purelib, "deps.pth"), "w") as f:  # the suite's dependencies; hrl_mjx itself from the wheel
    f.write(sysconfig.get_paths()["purelib"] + "\n")
  run(sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps", wheel, cwd=root)
  work = root / "elsewhere"
  work.mkdir()
  return python, work, purelib


def test_the_wheel_holds_the_configs_and_the_scene(installed):
  python, work, purelib = installed
  where = run(python, "-c", "import hrl_mjx, hrl_mjx.cli as c, hrl_mjx.tasks as t; "
              "print(hrl_mjx.__file__); print(c.CONFIG_DIR); print(t.get('grasp').scene)", cwd=work).stdout.split()
  assert all(p.startswith(purelib) for p in where), where  # not the checkout
  assert os.path.isfile(os.path.join(where[1], "config.yaml")) and os.path.isfile(where[2])
  assert glob.glob(os.path.join(where[1], "experiment", "solve.yaml"))


def test_the_installed_cli_trains_evaluates_renders_and_plots_from_another_folder(installed):
  python, work, _ = installed
  assert "Powered by Hydra" in run(python, "-m", "hrl_mjx.train", "--help", cwd=work).stdout
  job = run(python, "-m", "hrl_mjx.train", "--cfg", "job", "experiment=solve", cwd=work).stdout
  assert "tau: 10" in job and "action_mode: cartesian" in job and "task: grasp" in job
  run_dir = str(work / "run")
  run(python, "-m", "hrl_mjx.train", *TINY, f"total_steps={2 * STEPS_PER_ITER}", f"run_dir={run_dir}", cwd=work)
  assert os.path.isfile(os.path.join(run_dir, "metrics.csv"))
  out = run(python, "-m", "hrl_mjx.evaluate", f"run_dir={run_dir}", "episodes=3", cwd=work).stdout
  assert "3 deterministic episodes" in out and "reached" in out and "success" in out, out
  assert os.path.isfile(os.path.join(run_dir, "eval", "summary.json"))
  out = run(python, "-m", "hrl_mjx.render", f"run_dir={run_dir}", "episodes=2", "width=160", "height=120",
            "strip_frames=6", "fps=25", cwd=work).stdout
  assert "100 frames (2 episodes of 50 steps" in out and "filmstrip.png" in out, out
  assert os.path.isfile(os.path.join(run_dir, "render", "filmstrip.png"))
  run(python, "-m", "hrl_mjx.plots", run_dir, "--out", str(work / "plots"), cwd=work)
  assert os.path.isfile(os.path.join(work, "plots", "return.png"))
