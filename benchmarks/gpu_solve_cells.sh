# On the GPU machine, after `. benchmarks/gpu_setup.sh`: issue 6's table from benchmarks/solve.py, 3 seeds x
# the preset's 1,024 envs vmapped in one program per cell. The cell `solve` runs first and alone on the
# card, so its wall-clock is a figure; then `solve_flat`, `solve_bias` and the trajectory of solve's first seed
# (traj.npz, for hrl_mjx.render.write_media elsewhere) share the card at once, each held to a share of its
# memory, so their steps/s are not figures (their budget is the same in steps). Everything is packed into
# $OUT/solve_cells.tgz as each part ends, so a call cut by its time limit keeps what finished.
#   OUT=/path LIMIT=580 bash benchmarks/gpu_solve_cells.sh      # LIMIT: the whole command's seconds
#   OUT=/tmp/o LIMIT=900 bash benchmarks/gpu_solve_cells.sh --quick   # CPU smoke (arguments go to solve.py)
#   OUT=/path LIMIT=280 bash benchmarks/gpu_solve_cells.sh --seeds 2 --first-seed 1   # seeds 1 and 2 only
# SWEEP="ARGS" also runs benchmarks/tau_sweep.py --seeds 3 --parallel 3 ARGS (e.g. "--taus 10 20 --no-baselines")
# beside the second part, into sweep/ of the archive (issue 4; as shared, their steps/s are not figures either).
set -u
. "$(dirname "$0")/gpu_common.sh"
S=/tmp/sv; mkdir -p $S
pack() { pack_dir $S $OUT/solve_cells.tgz; }  # parts end at once
cell() {  # cell NAME MEMORY_FRACTION [solve.py args]
  local name=$1 mem=$2; shift 2; local L=$(left 15)
  [ $L -gt 90 ] || { echo "== $name skipped: $L s left"; return; }
  echo "== $name limit $L t=$(el)"
  XLA_PYTHON_CLIENT_MEM_FRACTION=$mem timeout $L python3 benchmarks/solve.py --seeds 3 --only $name \
    --out $S/$name "$@" > $S/$name.log 2>&1; echo "== $name rc $? t=$(el)"
  tail -n 3 $S/$name.log; cat $S/$name/$name/cell.json 2>/dev/null; echo; pack
}
traj() {
  local d=$(ls -d $S/solve/solve/*/checkpoints 2>/dev/null | head -n 1); [ -n "$d" ] || return
  save_traj ${d%/checkpoints} $S/traj.npz > $S/traj.log 2>&1; echo "== traj rc $? t=$(el)"; pack
}
sweep() {  # tau_sweep.py with the arguments in $SWEEP; each finished cell's folder is packed as it ends
  local L=$(left 20); [ -n "${SWEEP:-}" ] && [ $L -gt 120 ] || return
  echo "== sweep limit $L t=$(el): $SWEEP"
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout $L python3 benchmarks/tau_sweep.py --seeds 3 --parallel 3 \
    $SWEEP --out $S/sweep > $S/sweep.log 2>&1 &
  while kill -0 $! 2>/dev/null; do sleep 20; pack; done
  echo "== sweep done t=$(el)"; tail -n 20 $S/sweep.log; pack
}
cell solve 0.75 "$@"
if [ -n "${SWEEP:-}" ]; then M=0.2; else M=0.4; fi
cell solve_flat $M "$@" & cell solve_bias $M "$@" & traj & sweep & wait
ls -la $OUT; echo "end t=$(el)"
