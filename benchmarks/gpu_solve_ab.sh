# On the GPU machine, after `. benchmarks/gpu_setup.sh`: experiment=solve seeds 0 and 1 and flat PPO at the
# same budget, three processes sharing one GPU (a third of its memory each), each trained for 290 s of
# wall-clock (SIGTERM: the run checkpoints and exits) and then evaluated on 1,024 deterministic episodes.
#   OUT=/path/to/results bash benchmarks/gpu_solve_ab.sh [extra overrides for every run]
# Sharing the card slows each run: alone, `timeout -s TERM 290 python3 -m hrl_mjx.train experiment=solve ...`
# is issue 6's 5-minute run.
set -u
export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.3}  # a share of the card each; override to leave room for more
run() {  # name, overrides...
  name=$1; shift
  ( timeout -s TERM 290 python3 -m hrl_mjx.train experiment=solve total_steps=1000000000 log_every=10 \
      run_dir=$OUT/$name "$@" > $OUT/$name.log 2>&1
    timeout 100 python3 -m hrl_mjx.evaluate run_dir=$OUT/$name episodes=1024 > $OUT/${name}_eval.log 2>&1 ) &
}
run hier_s0 seed=0 "$@"
run hier_s1 seed=1 "$@"
run flat_s0 seed=0 mode=flat "$@"
wait
for n in hier_s0 hier_s1 flat_s0; do
  echo "== $n"; tail -c 300 $OUT/$n.log | tr '\r' '\n' | tail -2; tail -4 $OUT/${n}_eval.log
done
