# Sourced by the gpu_*.sh scripts: the clock of one device call. el: seconds since the script started;
# left M: what is left of LIMIT (the whole command's seconds, default 570) after a margin of M seconds.
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
LIMIT=${LIMIT:-570}; left() { echo $(( LIMIT - $1 - $(el) )); }
