"""The repository reads as a product: no history of trials in its files, a small tree, a short README, docs
whose paths exist, and no result file that the docs do not cite. Plain file reading: no JAX.

Each check is a function of a checkout's root and its tracked files, so the last test can run it on a small
checkout made to break it.
"""

import fnmatch
import functools
import os
import re
import shutil
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MB, KB = 2**20, 2**10
TREE_LIMIT, RESULTS_LIMIT, README_LIMIT = 10 * MB, 5 * MB, 12 * KB
RESULTS = "benchmarks/results/"
# A work record's numbering (the word session or issue, then a number, "#" allowed), and a results folder or file
# named after a session ("solve_cpu_s15/"): git history keeps the record, the tree says what holds now.
HISTORY = re.compile(r"(?i)\bsessions?[\s-]+#?\d+|\bissues?[\s-]+#?\d+")
HISTORY_NAME = re.compile(r"_s\d+(?![0-9A-Za-z])")
# What a README or docs page may cite as a repository path: a markdown link's target, and a backticked path
# under one of these folders (its first word: `python benchmarks/solve.py --seeds 3` is a command).
LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
CODE = re.compile(r"`([^`\n]+)`")
PREFIXES = ("benchmarks/", "docs/", "hrl_mjx/", "examples/", "notebooks/")
COMMANDS = ("python", "python3", "bash", "sh", ".", "pip", "cd", "cat", "ls")
PLACEHOLDER = re.compile(r"[<>{}$\[\]|]|\.\.\.|=")  # `benchmarks/results/solve_<platform>.json`: a pattern, not a path
CITED_RESULT = re.compile(r"benchmarks/results/[^\s`'\"()\[\]<>,;|]*")


def git_files(root: str) -> list[str]:
  """The tracked files of the checkout at root (paths relative to it, '/'-separated); skips without git."""
  if shutil.which("git") is None:
    pytest.skip("git is not installed: the tracked files cannot be listed")
  proc = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True)
  if proc.returncode != 0:
    pytest.skip(f"{root} is not a git checkout: {proc.stderr.decode(errors='replace').strip()}")
  return [p for p in proc.stdout.decode().split("\0") if p]


@functools.lru_cache(maxsize=None)
def tracked() -> tuple[str, ...]:
  """This checkout's tracked files that are in its working tree (a file deleted but not yet committed is not)."""
  return tuple(f for f in git_files(ROOT) if os.path.isfile(os.path.join(ROOT, f)))


def text_of(path: str) -> str | None:
  """A file's text, or None for a binary file (a NUL byte, or bytes that are not UTF-8) or a missing one."""
  try:
    with open(path, "rb") as f:
      data = f.read()
  except (FileNotFoundError, IsADirectoryError):
    return None
  if b"\0" in data[:8192]:
    return None
  try:
    return data.decode("utf-8")
  except UnicodeDecodeError:
    return None


def history_lines(root: str, files) -> list[str]:
  """'path:line: text' of every tracked text line that numbers a session or an issue, and every results path
  named after a session."""
  found = []
  for rel in files:
    if rel.startswith(RESULTS) and HISTORY_NAME.search(rel[len(RESULTS):]):
      found.append(f"{rel}: a results path named after a session ({HISTORY_NAME.search(rel[len(RESULTS):]).group()})")
    text = text_of(os.path.join(root, rel))
    for i, line in enumerate(text.splitlines() if text else [], 1):
      if HISTORY.search(line):
        found.append(f"{rel}:{i}: {line.strip()[:160]}")
  return found


def sizes(root: str, files, under: str = "") -> int:
  """Bytes of the files under `under`."""
  return sum(os.path.getsize(os.path.join(root, f)) for f in files if f.startswith(under))


def doc_pages(root: str) -> list[str]:
  """README.md and docs/*.md, relative to root."""
  docs = os.path.join(root, "docs")
  pages = sorted(f"docs/{f}" for f in os.listdir(docs) if f.endswith(".md")) if os.path.isdir(docs) else []
  return ["README.md", *pages] if os.path.isfile(os.path.join(root, "README.md")) else pages


def cited_paths(page: str, text: str) -> list[tuple[int, str, str]]:
  """(line, as written, repository path) of each path the page cites: links relative to the page's folder,
  backticked paths relative to the root. URLs, anchors and patterns are left out."""
  out = []
  for i, line in enumerate(text.splitlines(), 1):
    for target in LINK.findall(line):
      if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
        continue  # https:, mailto:, an anchor on the page
      path = target.split("#")[0].split("?")[0]
      if path:
        out.append((i, target, os.path.normpath(os.path.join(os.path.dirname(page), path)).replace(os.sep, "/")))
    for code in CODE.findall(line):
      words = code.split()
      while words and words[0] in COMMANDS:  # `python benchmarks/solve.py ...`: the script is the path
        words = words[1:]
      if not words or not words[0].startswith(PREFIXES) or PLACEHOLDER.search(words[0]) or "*" in words[0]:
        continue
      path = re.sub(r":\d+(-\d+)?$", "", words[0].rstrip(".,;:"))  # `hrl_mjx/cli.py:152`: a line of the file
      out.append((i, code, os.path.normpath(path).replace(os.sep, "/")))
  return out


def missing_paths(root: str) -> list[str]:
  """'page:line: written -> path' of each cited repository path that does not exist."""
  return [f"{page}:{i}: {written} -> {path}" for page in doc_pages(root)
          for i, written, path in cited_paths(page, text_of(os.path.join(root, page)) or "")
          if not os.path.exists(os.path.join(root, path))]


def uncited_results(root: str, files) -> list[str]:
  """The tracked files under benchmarks/results/ that no README or docs page cites: a page cites a file by its
  path (from the root, or `../benchmarks/results/...` from docs/), or a folder or glob pattern that holds it. The
  folder benchmarks/results/ itself covers nothing."""
  cited = set()
  for page in doc_pages(root):
    for c in CITED_RESULT.findall(text_of(os.path.join(root, page)) or ""):
      c = c.rstrip(".:")
      if c.rstrip("/") != RESULTS.rstrip("/"):
        cited.add(c.rstrip("/"))

  def covered(f):
    return any(f == c or f.startswith(c + "/") or ("*" in c and fnmatch.fnmatch(f, c)) for c in cited)

  return [f for f in files if f.startswith(RESULTS) and not covered(f)]


def listing(found, limit=60) -> str:
  return "\n".join(found[:limit]) + (f"\n... and {len(found) - limit} more" if len(found) > limit else "")


def test_no_tracked_file_numbers_a_session_or_an_issue():
  found = history_lines(ROOT, tracked())
  assert not found, f"{len(found)} lines number a session or an issue (say what holds now, not when):\n{listing(found)}"


def test_the_tracked_tree_and_its_results_are_small():
  tree, results = sizes(ROOT, tracked()), sizes(ROOT, tracked(), RESULTS)
  assert tree < TREE_LIMIT, f"the tracked files take {tree / MB:.1f} MB: at most {TREE_LIMIT / MB:.0f} MB"
  assert results < RESULTS_LIMIT, f"{RESULTS} takes {results / MB:.1f} MB: at most {RESULTS_LIMIT / MB:.0f} MB"


def test_the_readme_is_short():
  size = os.path.getsize(os.path.join(ROOT, "README.md"))
  assert size < README_LIMIT, f"README.md is {size / KB:.1f} KB: at most {README_LIMIT / KB:.0f} KB (long material goes to docs/)"


def test_every_path_the_readme_and_docs_cite_exists():
  found = missing_paths(ROOT)
  assert not found, f"{len(found)} cited paths do not exist:\n{listing(found)}"


def test_every_result_file_is_cited_by_the_docs():
  found = uncited_results(ROOT, tracked())
  assert not found, f"{len(found)} files under {RESULTS} are cited by no docs page or the README:\n{listing(found)}"


def test_each_check_catches_what_it_is_for(tmp_path):
  """A small checkout that passes every check, then one change per check that must fail it."""
  if shutil.which("git") is None:
    pytest.skip("git is not installed")

  def write(rel, text):
    path = tmp_path / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text) if isinstance(text, str) else path.write_bytes(text)

  def files():
    subprocess.run(["git", "add", "-A"], cwd=tmp_path, check=True, capture_output=True)
    return git_files(str(tmp_path))

  subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
  write("README.md", "See [the results](docs/results.md) and `benchmarks/solve.py`, `python benchmarks/solve.py "
        "--seeds 3`, `benchmarks/results/solve_<platform>.json`, [a site](https://example.org/x.md).\n")
  write("docs/results.md", "Table: [solve](../benchmarks/results/solve_cpu.json), figures in "
        "`benchmarks/results/figures/`.\n")
  write("benchmarks/solve.py", "print('session')  # the word alone is fine\n")
  write("benchmarks/results/solve_cpu.json", "{}\n")
  write("benchmarks/results/figures/a.png", b"\x89PNG\0 session %d" % 12)  # binary: not read
  root = str(tmp_path)
  assert history_lines(root, files()) == [] and missing_paths(root) == [] and uncited_results(root, files()) == []
  assert 0 < sizes(root, files()) < 1000 and sizes(root, files(), RESULTS) == 3 + 16

  write("benchmarks/solve.py", f"x = 1\n# tried in issue #{6}\n")
  write("hrl_mjx/a.yaml", f"k: 1  # Sessions {20}-25 showed\n")
  assert history_lines(root, files()) == [f"benchmarks/solve.py:2: # tried in issue #{6}",
                                          f"hrl_mjx/a.yaml:1: k: 1  # Sessions {20}-25 showed"]
  write("benchmarks/results/solve_cpu_s15/metrics.csv", "a\n")
  assert any(line.startswith("benchmarks/results/solve_cpu_s15/metrics.csv: a results path named after a session")
             for line in history_lines(root, files()))
  assert uncited_results(root, files()) == ["benchmarks/results/solve_cpu_s15/metrics.csv"]
  write("docs/results.md", "[solve](../benchmarks/results/solve_cpu.json), `benchmarks/results/figures/`, "
        "everything in benchmarks/results/.\n")
  assert uncited_results(root, files()) == ["benchmarks/results/solve_cpu_s15/metrics.csv"]  # the folder covers nothing
  write("docs/results.md", "[solve](../benchmarks/results/solve_cpu.json), `benchmarks/results/figures/`, "
        "`benchmarks/results/solve_cpu_s*/`.\n")
  assert uncited_results(root, files()) == []  # a pattern covers what it matches

  write("benchmarks/results/big.bin", b"\0" * (RESULTS_LIMIT + 1))
  assert sizes(root, files(), RESULTS) > RESULTS_LIMIT

  write("README.md", "`benchmarks/gone.py`, [a page](docs/none.md#part), `hrl_mjx/cli.py:10`, "
        "`python benchmarks/solve.py`.\n")
  assert sorted(missing_paths(root)) == ["README.md:1: benchmarks/gone.py -> benchmarks/gone.py",
                                         "README.md:1: docs/none.md#part -> docs/none.md",
                                         "README.md:1: hrl_mjx/cli.py:10 -> hrl_mjx/cli.py"]
