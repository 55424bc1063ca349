"""The notebooks run end to end in a Jupyter kernel with HRL_MJX_NOTEBOOK_SMALL=1 (tiny runs on the CPU),
leaving out the cells tagged skip-ci (installs). They use the tests' tiny settings, so the persistent
compilation cache (HRL_MJX_JAX_CACHE, exported by conftest) serves their compiled programs."""

import glob
import os

import nbformat
import pytest

from cli_utils import ROOT, TINY

NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))
SKIP_TAGS = {"skip-ci"}
# What each notebook must have printed or shown: a wrong API call or an empty result breaks these.
EXPECTED = {
    "01_quickstart.ipynb": ["iterations,", "| success_rate |", "frames ->", "<video"],
    "02_tau_comparison.ipynb": ["plain alpha, tau=10, seed 0: trained", "| biased alpha, tau=10 | 1 |"],
    "03_bring_your_own_scene.ipynb": ["env.w_lift: 2.0 -> 4.0", "env.object_x: (0.25, 0.42) -> (0.3, 0.45)",
                                      "refused: env.c3=0.5 is invalid", "| new task | 1 |"],
}


def tags(cell):
  return set(cell.metadata.get("tags", []))


def outputs(nb) -> str:
  """Everything the executed notebook printed or displayed, as text (HTML and Markdown included)."""
  parts = []
  for cell in nb.cells:
    for out in cell.get("outputs", []):
      parts.append(out.get("text", ""))
      for mime in ("text/plain", "text/markdown", "text/html"):
        parts.append(out.get("data", {}).get(mime, ""))
  return "\n".join(parts)


def test_the_notebooks_are_there():
  assert sorted(EXPECTED) == [os.path.basename(p) for p in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_parameter_cell_switches_to_the_tests_tiny_settings(path, monkeypatch):
  """SMALL comes from the environment, and its settings are the tests' TINY (else the cache misses)."""
  nb = nbformat.read(path, as_version=4)
  params = [c for c in nb.cells if "parameters" in tags(c)]
  installs = [c for c in nb.cells if tags(c) & SKIP_TAGS]
  assert len(params) == 1 and len(installs) == 1 and "pip" in installs[0].source
  assert nb.cells.index(installs[0]) < nb.cells.index(params[0])
  for value, small in (("1", True), ("0", False)):
    monkeypatch.setenv("HRL_MJX_NOTEBOOK_SMALL", value)
    ns = {}
    exec(params[0].source, ns)
    assert ns["SMALL"] is small and ns["TINY"] == TINY


@pytest.mark.timeout(2400)  # cold compilation cache: several minutes per new config on 2 cores
@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_runs_end_to_end(path, tmp_path, monkeypatch):
  from nbclient import NotebookClient

  nb = nbformat.read(path, as_version=4)
  nb.cells = [c for c in nb.cells if not tags(c) & SKIP_TAGS]
  monkeypatch.setenv("HRL_MJX_NOTEBOOK_SMALL", "1")  # the kernel inherits this process's environment
  monkeypatch.setenv("HRL_MJX_NOTEBOOK_RUNS", str(tmp_path / "runs"))
  NotebookClient(nb, timeout=1800, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
  text = outputs(nb)
  for expected in EXPECTED[os.path.basename(path)]:
    assert expected in text, expected
  assert "image/png" in str([c.get("outputs") for c in nb.cells])  # the plots were shown
  assert os.listdir(tmp_path / "runs")
