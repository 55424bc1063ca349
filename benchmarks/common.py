"""Shared plumbing of the benchmark scripts: their input checks, a results table on stdout and a JSON file.

JAX is imported where a function needs it: scaling.py sets XLA_FLAGS (its fake devices) after parsing its flags."""

import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import time

RESULTS_DIR = os.path.join(os.path.dirname(__file__), "results")


class UsageExit(SystemExit):
  """Exit code 2 for bad input, whose line `error: ...` is already on stderr; str() is that line."""

  def __init__(self, line: str):
    super().__init__(2)
    self.line = line

  def __str__(self):
    return self.line


def refuse(message: str):
  """Bad input: `error: MESSAGE` as one line on stderr, then exit code 2 (as argparse), before anything runs."""
  line = "error: " + re.sub(r"\s*\n\s*", " ", str(message).strip())
  print(line, file=sys.stderr, flush=True)
  raise UsageExit(line)


class ArgumentParser(argparse.ArgumentParser):
  """argparse's parser whose usage errors are one line, `error: --flag VALUE: what is allowed`, exit code 2
  (argparse's own prints the usage first); --help prints the usage."""

  def error(self, message):
    refuse(re.sub(r"^argument ([^:]+): ", r"\1 ", message))


def integer(low: int, high: int | None = None):
  """An argparse type: an integer in [low, high] (no high: >= low), else one line naming the value and the range."""
  allowed = f"integers >= {low}" if high is None else f"integers in [{low}, {high}]"

  def parse(text: str) -> int:
    try:
      value = int(text)
    except ValueError:
      value = None
    if value is None or value < low or (high is not None and value > high):
      raise argparse.ArgumentTypeError(f"{text}: allowed are {allowed}")
    return value

  return parse


def _size(v) -> str:
  return " ".join(map(str, v)) if isinstance(v, list) else f"{v:,}" if isinstance(v, int) else str(v)


def sizes_help(full: dict, quick: dict, dest: str) -> str:
  """'default D, --quick Q' of flag `dest`, for its --help (fill_sizes gives these values)."""
  default, small = full[dest], quick.get(dest, full[dest])
  return f"default {_size(default)}" + (f", --quick {_size(small)}" if small != default else "")


# --quick and a size given explicitly: the explicit value is kept (fill_sizes).
QUICK_HELP = "tiny sizes for a CPU smoke run; a flag given explicitly keeps its value (its help names both sizes)"


def fill_sizes(args, full: dict, quick: dict) -> None:
  """Each flag of `full` ({dest: default}) left out of the command line (None): quick's value with --quick (where
  `quick` has one), else its default. A flag given explicitly keeps its value, --quick or not."""
  for dest, default in full.items():
    if getattr(args, dest) is None:
      setattr(args, dest, quick.get(dest, default) if args.quick else default)


def flag_error(error: Exception, flags: dict[str, str]) -> str:
  """A config error ('tau=7 is invalid: must be a divisor of episode_length (500)') with each config key of
  `flags` ({key: flag}) named as the flag that sets it: '--tau 7 is invalid: ... of --episode-length (500)'."""
  text = str(error)
  for key, flag in flags.items():
    text = re.sub(rf"(?<![\w.])(env\.)?{re.escape(key)}\b", flag, text)
  return re.sub(r"^(--[\w-]+)=", r"\1 ", text)


def _below_a_file(path: str) -> str | None:
  """The nearest existing path above `path` where it is a file (nothing can be made below it), else None."""
  parent = os.path.dirname(os.path.abspath(path))
  while not os.path.exists(parent):
    parent = os.path.dirname(parent)
  return None if os.path.isdir(parent) else parent


def check_out_folder(path: str, flag: str = "--out") -> None:
  """Refuse (one line) an out folder that is a file or lies below one."""
  if os.path.exists(path) and not os.path.isdir(path):
    refuse(f"{flag} {path}: a file: allowed is a folder (new, or of an earlier run)")
  if _below_a_file(path):
    refuse(f"{flag} {path}: below the file {_below_a_file(path)}: allowed is a folder (new, or of an earlier run)")


def check_out_file(path: str | None, flag: str = "--out") -> None:
  """Refuse (one line) an out JSON path that is a folder or lies below a file (None: the default path)."""
  if path is None:
    return
  if os.path.isdir(path):
    refuse(f"{flag} {path}: a folder: allowed is the path of a JSON file")
  if _below_a_file(path):
    refuse(f"{flag} {path}: below the file {_below_a_file(path)}: allowed is the path of a JSON file")


def cpu_model(path: str = "/proc/cpuinfo") -> str:
  """The CPU's model name, family/model numbers and widest vector ISA from /proc/cpuinfo (Linux), else ''.

  One seed's CPU training can differ between CPUs (the tests' tiny run differs between an Intel CPU and an
  AMD EPYC), and a masked name ("AMD EPYC") hides the generation, whose vector width XLA compiles for; so a
  CPU figure names all three."""
  try:
    with open(path) as f:
      first = f.read().split("\n\n")[0]  # the first processor's block
  except OSError:
    return ""
  info = {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in first.splitlines() if ":" in line)}
  flags = info.get("flags", "").split()
  isa = next((f for f in ("avx512f", "avx2", "avx") if f in flags), "")
  family = f"family {info['cpu family']} model {info['model']}" if "cpu family" in info and "model" in info else ""
  return ", ".join(p for p in (info.get("model name", ""), family, isa) if p)


def device_name() -> str:
  import jax

  dev = jax.devices()[0]
  if dev.platform != "cpu":
    return dev.device_kind
  parts = [cpu_model(), platform.processor() or platform.machine(), f"{os.cpu_count()} cores"]
  return f"CPU ({', '.join(p for p in parts if p)})"


def commit() -> str:
  """This checkout's short commit, or $HRL_MJX_COMMIT where there is no git (the GPU machine's copy)."""
  if os.environ.get("HRL_MJX_COMMIT"):
    return os.environ["HRL_MJX_COMMIT"]
  try:
    return subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], text=True,
                                   stderr=subprocess.DEVNULL, cwd=os.path.dirname(__file__)).strip()
  except (OSError, subprocess.CalledProcessError):
    return "unknown"


START_COMMIT = commit()  # taken when the script starts: a long run may end after HEAD has moved on


def timed(fn, *args):
  """(result, seconds) of fn(*args), blocking until the result is computed."""
  import jax

  start = time.perf_counter()
  out = jax.block_until_ready(fn(*args))
  return out, time.perf_counter() - start


def report(name: str, rows: list[dict], out: str | None = None, table: list[dict] | None = None, **meta) -> str:
  """Print rows (or `table`, the same rows put for reading) as a table and write rows, with the device,
  date and commit, as JSON. The table's columns are all rows' keys; a row without one shows '-'."""
  import jax

  table = table or rows
  keys = list(dict.fromkeys(k for r in table for k in r))  # rows of different kinds may have their own columns
  widths = [max(len(k), *(len(_fmt(r.get(k, "-"))) for r in table)) for k in keys]
  print(" | ".join(k.rjust(w) for k, w in zip(keys, widths)))
  print("-+-".join("-" * w for w in widths))
  for r in table:
    print(" | ".join(_fmt(r.get(k, "-")).rjust(w) for k, w in zip(keys, widths)))
  record = {"benchmark": name, "device": device_name(), "jax": jax.__version__, "commit": START_COMMIT,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            **meta, "rows": rows}
  out = out or os.path.join(RESULTS_DIR, f"{name}_{jax.devices()[0].platform}.json")
  os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
  with open(out, "w") as f:
    json.dump(record, f, indent=1)
  print(f"wrote {out} ({record['device']}, commit {record['commit']})")
  return out


def _fmt(v) -> str:
  if isinstance(v, float):  # a small non-zero figure (a difference, a rate) keeps its digits
    return f"{v:,.1f}" if v == 0 or abs(v) >= 0.05 else f"{v:.3g}"
  return str(v)
