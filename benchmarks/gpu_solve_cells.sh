# On the GPU machine, after `. benchmarks/gpu_setup.sh`: issue 6's table, one benchmarks/solve.py cell at a
# time (solve, solve_flat, solve_bias: 3 seeds x the preset's 1,024 envs vmapped in one program per cell),
# each packed into $OUT/solve_cells.tgz as soon as it ends, so a call cut by its time limit keeps the
# cells it finished; then the trajectory of solve seed 0 as traj.npz for rendering elsewhere
# (python -m hrl_mjx.render reads checkpoints; hrl_mjx.render.write_media draws from the arrays).
#   OUT=/path LIMIT=580 bash benchmarks/gpu_solve_cells.sh      # LIMIT: the whole command's seconds
#   OUT=/tmp/o LIMIT=900 bash benchmarks/gpu_solve_cells.sh --quick   # CPU smoke (arguments go to solve.py)
set -u
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
LIMIT=${LIMIT:-580}; S=/tmp/sv; mkdir -p $S
pack() { (cd $S && tar czf $OUT/solve_cells.tgz --exclude=checkpoints --exclude='jit_*' .); }
for cell in solve solve_flat solve_bias; do
  L=$(( LIMIT - 15 - $(el) )); echo "== $cell limit $L t=$(el)"
  [ $L -gt 90 ] || break
  timeout $L python3 benchmarks/solve.py --seeds 3 --only $cell --out $S/$cell "$@" > $S/$cell.log 2>&1; echo "rc $? t=$(el)"
  tail -n 3 $S/$cell.log; cat $S/$cell/$cell/cell.json 2>/dev/null; pack
done
L=$(( LIMIT - 10 - $(el) ))
[ $L -gt 45 ] && [ -d $S/solve/solve/0/checkpoints ] && timeout $L python3 -c "
import numpy as np; from hrl_mjx.render import trajectory
env,q,v,a,s = trajectory('$S/solve/solve/0', 4)
np.savez_compressed('$S/traj.npz', s_qpos=q, s_qvel=v, s_alpha=a, s_step=s)" > $S/traj.log 2>&1; pack; ls -la $OUT; echo "end t=$(el)"
