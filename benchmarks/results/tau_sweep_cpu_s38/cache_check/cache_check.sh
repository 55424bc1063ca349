# the same --quick cell twice on one JAX cache, before (ce679da) and after (this change)
cd /work/main
for v in old new; do
  src=$([ $v = old ] && echo /tmp/s38/old || echo /work/main)
  rm -rf /tmp/s38/qc_$v
  for r in cold warm; do
    s=$(date +%s)
    (cd $src && HRL_MJX_JAX_CACHE=/tmp/s38/qc_$v/cache /tmp/venv/bin/python benchmarks/tau_sweep.py --quick --only exp1_tau5 --chunk-steps 640 --out /tmp/s38/qc_$v/$r > /tmp/s38/qc_$v.$r.log 2>&1)
    echo "$v $r rc=$? wall=$(( $(date +%s) - s ))s entries=$(ls /tmp/s38/qc_$v/cache | wc -l) $(grep -h '"compile_s"\|"train_s"' /tmp/s38/qc_$v/$r/*/cell.json | tr -d ' \n')"
  done
done
