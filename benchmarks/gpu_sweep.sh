# On the GPU machine, after `. benchmarks/gpu_setup.sh`: benchmarks/tau_sweep.py ARGS --out $DIR, stopped at LIMIT
# (the whole command's seconds), then each folder of DIR packed into $OUT/<folder>.tgz: a finished cell with the
# latest checkpoints of the seeds in CKPT_SEEDS only (default "0"; Klimek's two skills with all of theirs), a cut
# cell with OUT/<cell>/partial (its last chunk's state, with --chunk-steps). A cell that was finished when the call
# began (a skill carried in for the Klimek manager) is not packed again. Unpack them into DIR here and carry DIR:
# the same command then continues the sweep (finished cells kept, cut ones resumed).
# The device returns at most 8 files: six cells, logs/ and summary.json (jax_cache.tgz where one is left); with
# --merge-bias a pair's first cell holds both cells' partial/ (see the parts below).
# The carry is 64 MiB and a cut cell's partial/ is about 3.6 MB a seed: move benchmarks/results/ (37 MB, not
# needed there) out of the working tree for the call and back after it, and carry [".whl", "$DIR"] (session 35).
#   DIR=.gpu_sweep OUT=/path LIMIT=550 bash benchmarks/gpu_sweep.sh --seeds 3 --steps 20000000 --chunk-steps 1000000 \
#     --rollout 80 --no-baselines --parallel 3
#   DIR=.gpu_sweep OUT=/path LIMIT=560 bash benchmarks/gpu_sweep.sh --seeds 3 --steps 20000000 --chunk-steps 1000000 \
#     --rollout 80 --no-baselines --only exp1_tau10 exp2_tau10 --merge-bias   # one program of 6 x 512 envs (session 37)
#   DIR=/tmp/q OUT=/tmp/o LIMIT=900 bash benchmarks/gpu_sweep.sh --quick --only exp1_tau5 --chunk-steps 640   # CPU smoke
# JAX's compilation cache comes back as $OUT/jax_cache.tgz (or its parts); unpacked here into .jax_cache/ and
# carried too (if it fits the 64 MiB), the next call on the same kind of card loads its programs instead of
# compiling them again. The cache folder's path is part of JAX's key (XLA's autotune cache folder is in the compile
# options): keep HRL_MJX_JAX_CACHE the same (gpu_setup.sh: /tmp/jax_cache). CPU smoke, same path both times: 183 s,
# then 112 s.
set -u
. "$(dirname "$0")/gpu_common.sh"
JC=${HRL_MJX_JAX_CACHE:-$HOME/.cache/hrl_mjx/jax}  # as hrl_mjx's default
[ -d .jax_cache ] && mkdir -p "$JC" && cp -r .jax_cache/. "$JC/"
# A cell already finished when the call starts (carried in for the Klimek manager, say) does not come back again.
before=$(for c in "$DIR"/*/; do [ -f "$c/cell.json" ] && basename "$c"; done)
L=$(left 40)
echo "== sweep limit $L t=$(el): $*"
timeout -s TERM $L python3 benchmarks/tau_sweep.py "$@" --out "$DIR"; echo "== sweep rc $? t=$(el)"
for c in "$DIR"/*/; do
  n=$(basename "$c")
  if grep -qx "$n" <<<"$before"; then echo "== $n was finished before this call: not packed"; continue; fi
  case $n in  # the Klimek manager (a later call's) loads its skills' checkpoints: about 3.6 MB a seed
    klimek_reacher|klimek_gripper) tar czf "$OUT/$n.tgz" -C "$DIR" "$n" ;;
    # The latest checkpoints of the seeds in CKPT_SEEDS (default 0; about 3.6 MB each) come back, for `python -m
    # hrl_mjx.render` here; the others' do not (move finished cells out of DIR before the next call: they would
    # fill the carry). A cut cell's partial/ comes back whole.
    *) ex=()
       for d in "$c"*/; do
         s=$(basename "$d"); [[ $s =~ ^[0-9]+$ ]] || continue
         [[ " ${CKPT_SEEDS:-0} " == *" $s "* ]] && ex+=("--exclude=$n/$s/checkpoints/best") || ex+=("--exclude=$n/$s/checkpoints")
       done
       tar czf "$OUT/$n.tgz" -C "$DIR" ${ex[@]+"${ex[@]}"} "$n" ;;
  esac
done
[ -f "$DIR/summary.json" ] && cp "$DIR/summary.json" "$OUT/"
[ -d "$JC" ] && tar czf "$OUT/jax_cache.tgz" -C "$JC" .
# The device returns files of 16 MiB at most: a bigger tgz (a --merge-bias pair's partial/ of 3 seeds each is about
# 22 MB; the cache after two cells' training and evaluation, 20 MB) comes back in 15 MiB parts, NAME.tgz.00, .01,
# ...: unpack with `cat NAME.tgz.* | tar xz -C DIR` (the cache: `-C .jax_cache`).
for t in "$OUT"/*.tgz; do
  [ -f "$t" ] || continue
  [ "$(stat -c %s "$t")" -gt 15728640 ] && split -b 15M -d "$t" "$t." && rm "$t"
done
# ... and 8 files, 64 MiB together, at most: the cache is dropped first (session 41: 20 MB, left out whole)
if [ "$(ls "$OUT" | wc -l)" -gt 8 ] || [ "$(du -cb "$OUT" | tail -1 | cut -f1)" -gt 66060288 ]; then
  rm -f "$OUT"/jax_cache.tgz* && echo "== the compilation cache stays behind: more than 8 files or 63 MiB"
fi
ls -la "$OUT"; echo "end t=$(el)"
