# On the GPU machine, after `. benchmarks/gpu_setup.sh`: issue 6's levers side by side. Each NAME ARGS pair
# runs `benchmarks/solve.py --seeds 3 --only solve --out $S/NAME ARGS` (3 seeds in one vmapped program), one
# pair at a time, alone on the card, so each one's compile_s + train_s is a figure. Meanwhile the previous
# pair's best seed plays 4 deterministic episodes into NAME_traj.npz (for hrl_mjx.render.write_media
# elsewhere). Everything is packed into $OUT/solve_levers.tgz as each part ends, so a call cut by its time
# limit keeps what finished.
#   OUT=/path LIMIT=570 bash benchmarks/gpu_solve_levers.sh mb8 "algo.num_minibatches=8" e512 "envs=512"
#   OUT=/path LIMIT=570 bash benchmarks/gpu_solve_levers.sh flat "--only solve_flat"   # a later --only wins
#   OUT=/tmp/o LIMIT=900 bash benchmarks/gpu_solve_levers.sh a "--quick" b "--quick algo.num_minibatches=2"  # CPU smoke
set -u
. "$(dirname "$0")/gpu_common.sh"
[ $# -gt 0 ] && [ $(($# % 2)) -eq 0 ] || { echo "usage: gpu_solve_levers.sh NAME ARGS [NAME ARGS ...]"; exit 2; }
S=/tmp/sl; mkdir -p $S
pack() { pack_dir $S $OUT/solve_levers.tgz; }
best_traj() {  # best_traj NAME: the trajectory of the cell's seed with the highest evaluation success
  local best=$(python3 -c "
import glob, json
runs = glob.glob('$S/$1/*/*/eval/summary.json')
print(max(runs, key=lambda p: json.load(open(p))['success_rate']).rsplit('/eval/', 1)[0] if runs else '')")
  [ -n "$best" ] || return
  save_traj $best $S/$1_traj.npz > $S/$1_traj.log 2>&1; echo "== $1 traj rc $? t=$(el)"
}
lever() {  # lever NAME ARGS
  local name=$1 L=$(left 15)
  [ $L -gt 90 ] || { echo "== $name skipped: $L s left"; return; }
  echo "== $name limit $L t=$(el): $2"
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.7 timeout $L python3 benchmarks/solve.py --seeds 3 --only solve --out $S/$name \
    $2 > $S/$name.log 2>&1; echo "== $name rc $? t=$(el)"
  tail -n 6 $S/$name.log; pack
}
while [ $# -gt 0 ]; do lever "$1" "$2"; (best_traj "$1"; pack) & shift 2; done
wait; ls -la $OUT; echo "end t=$(el)"
