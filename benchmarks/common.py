"""Shared plumbing of the benchmark scripts: a results table on stdout and a JSON file."""

import datetime
import json
import os
import platform
import subprocess
import time

import jax

RESULTS_DIR = os.path.join(os.path.dirname(__file__), "results")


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
  start = time.perf_counter()
  out = jax.block_until_ready(fn(*args))
  return out, time.perf_counter() - start


def report(name: str, rows: list[dict], out: str | None = None, table: list[dict] | None = None, **meta) -> str:
  """Print rows (or `table`, the same rows put for reading) as a table and write rows, with the device,
  date and commit, as JSON. The table's columns are all rows' keys; a row without one shows '-'."""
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
