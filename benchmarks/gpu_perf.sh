# On the GPU machine, after `. benchmarks/gpu_setup.sh`: issue 5's and issue 8's figures in one call, one
# script at a time, each given what is left of LIMIT, each writing its JSON and log straight into $OUT:
#   thr      throughput.py at 4,096 envs: raw env.step, hierarchical, flat and brax ppo.train, one process
#   det      the hierarchical row again under XLA_FLAGS=--xla_gpu_deterministic_ops=true (issue 8's cost);
#            both hierarchical rows' repeat_max_diff: the same seed twice in one process, without and with the flag
#   envs     env_throughput.py from 512 to 32,768 envs (where the physics stops scaling)
#   levers   levers.py at 4,096 envs (solver settings, with the scripted grasp as a physics check)
#   OUT=/path LIMIT=570 bash benchmarks/gpu_perf.sh [step ...]     # default: all four, in this order
set -u
. "$(dirname "$0")/gpu_common.sh"
step() {
  local name=$1; shift; local L=$(left 10)
  [ $L -gt 60 ] || { echo "== $name skipped: $L s left"; return; }
  echo "== $name limit $L t=$(el)"
  timeout $L "$@" > $OUT/$name.log 2>&1; echo "rc $? t=$(el)"; tail -n 14 $OUT/$name.log
}
for s in ${@:-thr det envs levers}; do
  case $s in
    thr) step thr python3 benchmarks/throughput.py --envs 4096 --iters 3 --out $OUT/thr.json ;;
    det) step det env XLA_FLAGS=--xla_gpu_deterministic_ops=true python3 benchmarks/throughput.py \
           --envs 4096 --iters 3 --skip raw flat brax --out $OUT/thr_det.json ;;
    envs) step envs python3 benchmarks/env_throughput.py --envs 512 1024 2048 4096 8192 16384 32768 --out $OUT/envs.json ;;
    levers) step levers python3 benchmarks/levers.py --envs 4096 --out $OUT/levers.json ;;
    *) echo "unknown step $s (allowed: thr det envs levers)"; exit 2 ;;
  esac
done
echo "end t=$(el)"
