# On the GPU machine, after `. benchmarks/gpu_setup.sh`: benchmarks/tau_sweep.py ARGS --out $DIR, stopped at LIMIT
# (the whole command's seconds), then each folder of DIR packed into $OUT/<folder>.tgz: a finished cell without its
# seeds' checkpoints, a cut cell with OUT/<cell>/partial (its last chunk's state, with --chunk-steps). Unpack them
# into DIR here and carry DIR: the same command then continues the sweep (finished cells kept, cut ones resumed).
# The device returns at most 8 files: six cells, logs/ and summary.json. The carry is 64 MiB and a cut cell's
# partial/ is about 3.6 MB a seed: move benchmarks/results/ (37 MB, not needed there) out of the working tree
# for the call and back after it, and carry [".whl", "$DIR"] (session 35).
#   DIR=.gpu_sweep OUT=/path LIMIT=590 bash benchmarks/gpu_sweep.sh --seeds 3 --steps 20000000 --chunk-steps 2000000 \
#     --rollout 80 --no-baselines --parallel 3
#   DIR=/tmp/q OUT=/tmp/o LIMIT=900 bash benchmarks/gpu_sweep.sh --quick --only exp1_tau5 --chunk-steps 640   # CPU smoke
set -u
. "$(dirname "$0")/gpu_common.sh"
L=$(left 40)
echo "== sweep limit $L t=$(el): $*"
timeout -s TERM $L python3 benchmarks/tau_sweep.py "$@" --out "$DIR"; echo "== sweep rc $? t=$(el)"
for c in "$DIR"/*/; do
  n=$(basename "$c")
  tar czf "$OUT/$n.tgz" -C "$DIR" --exclude="$n/[0-9]*/checkpoints" "$n"
done
[ -f "$DIR/summary.json" ] && cp "$DIR/summary.json" "$OUT/"
ls -la "$OUT"; echo "end t=$(el)"
