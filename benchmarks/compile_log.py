"""Where the time of a run of JAX programs goes: XLA compiles, traces and lowerings, summed per test.

    mkdir -p /tmp/cold && PYTHONPATH=benchmarks/compile_log_site HRL_MJX_COMPILE_LOG=/tmp/c.tsv \
        HRL_MJX_JAX_CACHE=/tmp/cold python -m pytest -p no:cacheprovider       # a cold suite, as CI runs it
    python benchmarks/compile_log.py /tmp/c.tsv --top 25

benchmarks/compile_log_site/sitecustomize.py writes the log (every process: the workers, the CLI subprocesses,
the notebook kernels). A test's compile time counts XLA compilations (a persistent-cache hit is a load, counted
as such); trace is JAX's tracing and lowering to MLIR, which the persistent cache never saves. Processes share
the cores, so the figures are work done, not wall time.
"""

import argparse
import collections
import os
import re
import sys

sys.path.insert(0, os.path.dirname(__file__))
from common import report  # noqa: E402

PATTERNS = {
    "compile_s": re.compile(r"Finished XLA compilation of (\S+) in ([\d.e+-]+) sec"),
    "trace_s": re.compile(r"Finished tracing \+? ?(?:transforming )?(\S+) for \S+ in ([\d.e+-]+) sec"),
    "lower_s": re.compile(r"Finished jaxpr to MLIR module conversion (\S+) in ([\d.e+-]+) sec"),
}


def read(path: str):
  """[(test, pid, kind, program, seconds)] and {test: cache hits} from a log of compile_log_site."""
  events, hits = [], collections.Counter()
  with open(path) as f:
    for line in f:
      parts = line.rstrip("\n").split("\t")
      if len(parts) != 4:
        continue
      _, pid, test, msg = parts
      test = test.split(" (")[0]  # "path::name (call)" -> "path::name"
      if "cache hit" in msg.lower():
        hits[test] += 1
      for kind, pattern in PATTERNS.items():
        m = pattern.match(msg)
        if m:
          events.append((test, pid, kind, m.group(1), float(m.group(2))))
  return events, hits


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("log")
  p.add_argument("--top", type=int, default=25, help="tests shown (by compile + trace + lower)")
  p.add_argument("--min-compile", type=float, default=2.0, help="compiles listed one by one from this many s")
  p.add_argument("--logged-commit", default=None, help="the commit the logged run ran (default: this checkout's)")
  p.add_argument("--out", default=None)
  args = p.parse_args(argv)
  events, hits = read(args.log)
  per = collections.defaultdict(lambda: collections.Counter())
  for test, _, kind, _, sec in events:
    per[test][kind] += sec
  rows = sorted(({"test": t, **{k: round(c[k], 1) for k in PATTERNS}, "cache_hits": hits[t],
                  "total_s": round(sum(c.values()), 1)} for t, c in per.items()), key=lambda r: -r["total_s"])
  totals = {k: round(sum(r[k] for r in rows), 1) for k in PATTERNS}
  compiles = sorted(({"program": prog, "test": t, "compile_s": round(sec, 1)} for t, _, kind, prog, sec in events
                     if kind == "compile_s" and sec >= args.min_compile), key=lambda r: -r["compile_s"])
  report("compile_log", rows, args.out, table=rows[:args.top], log=args.log, logged_commit=args.logged_commit, totals=totals,
         processes=len({e[1] for e in events}), compiles=compiles)
  print(f"totals: {totals}; {len(compiles)} compiles of {args.min_compile} s or more")
  return rows


if __name__ == "__main__":
  main()
