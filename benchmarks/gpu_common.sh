# Sourced by the gpu_*.sh scripts: the clock of one device call. el: seconds since the script started;
# left M: what is left of LIMIT (the whole command's seconds, default 570) after a margin of M seconds.
# pack_dir DIR TGZ: DIR's results (no checkpoints or compile caches) into TGZ, one writer at a time.
# save_traj RUN_DIR NPZ: 4 deterministic episodes of a run into NPZ (for hrl_mjx.render.write_media
# elsewhere), given what is left of LIMIT; skipped under 45 s.
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
LIMIT=${LIMIT:-570}; left() { echo $(( LIMIT - $1 - $(el) )); }
pack_dir() { (cd "$1" && flock "$1/.lock" tar czf "$2" --exclude=.lock --exclude=checkpoints --exclude='jit_*' .); }
save_traj() {
  local L=$(left 10); [ $L -gt 45 ] || return 1
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.1 timeout $L python3 -c "
import numpy as np; from hrl_mjx.render import trajectory
env, q, v, a, s = trajectory('$1', 4)
np.savez_compressed('$2', s_qpos=q, s_qvel=v, s_alpha=a, s_step=s, run_dir='$1')"
}
