# On the GPU machine, after `. benchmarks/gpu_setup.sh`: several experiment=solve runs sharing one GPU
# (a share of its memory each), each trained for the preset's total_steps (its learning rates fall to 0
# there) or 290 s of wall-clock, whichever comes first (SIGTERM: the run checkpoints and exits), then
# evaluated on 1,024 deterministic episodes, from its latest and from its best checkpoint.
#   OUT=/path/to/results bash benchmarks/gpu_solve_ab.sh ["NAME override ..." ...]
# Each argument is one run: its folder name, then its overrides. With none: seeds 0 and 1 of the preset
# and flat PPO (seed 0). $EXTRA (overrides for every run) and $XLA_PYTHON_CLIENT_MEM_FRACTION (each
# run's share, default 0.3) may be set. Sharing the card slows each run about as many times as there
# are runs (2026-12-15, H100: five jobs, a fifth of the speed each); alone,
# `timeout -s TERM 290 python3 -m hrl_mjx.train experiment=solve ...` is issue 6's 5-minute run.
set -u -f  # -f: the word splitting below must not expand Hydra lists ([a,b]) as file patterns
mkdir -p "$OUT"
export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.3}
[ $# -gt 0 ] || set -- "hier_s0 seed=0" "hier_s1 seed=1" "flat_s0 seed=0 mode=flat"
for spec in "$@"; do  # all checked before any run starts
  [ -n "${spec// /}" ] || { echo "gpu_solve_ab.sh: an empty run argument (want \"NAME override ...\")" >&2; exit 2; }
done
names=()
for spec in "$@"; do
  set -- $spec; name=$1; shift; names+=("$name")
  ( timeout -s TERM 290 python3 -m hrl_mjx.train experiment=solve log_every=10 \
      run_dir=$OUT/$name ${EXTRA:-} "$@" > $OUT/$name.log 2>&1
    for ck in latest best; do
      timeout 100 python3 -m hrl_mjx.evaluate run_dir=$OUT/$name episodes=1024 checkpoint=$ck > $OUT/${name}_eval_$ck.log 2>&1
    done ) &
done
wait
for n in "${names[@]}"; do
  echo "== $n"; tail -c 300 $OUT/$n.log | tr '\r' '\n' | tail -2; tail -n 4 $OUT/${n}_eval_latest.log $OUT/${n}_eval_best.log
done
