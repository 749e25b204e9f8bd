#!/usr/bin/env bash
# Device session 4 (issue 6): does putting XLA:GPU's while loops and
# conditionals into CUDA graphs (command buffers) remove the per-iteration
# host syncs that make one MJX walker step cost ~10 ms on an H100? Then the
# N=1 pair (rcjax, Brax) under whichever setting stepped walker faster.
#   bash experiments/gpu_command_buffer.sh "$OUT"
set -u
out=${1:?out dir}
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
graphs="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"
XLA_FLAGS="$graphs" timeout 170 python -m experiments.bench_envs \
  --env walker-run pendulum-swingup --batch 1 32 --physics fast --compile-threads 8 \
  --out "$out/envs_graphs.json" > "$out/envs_graphs.log" 2>&1
echo "bench_envs with $graphs: rc=$?"
grep '^{' "$out/envs_graphs.log"
# walker-run batch 1 (fast) without the flag, measured earlier this session on an H100: 95.5 env-steps/s
best=$(python - "$out/envs_graphs.json" <<'PY'
import json, sys
try:
    r = [x for x in json.load(open(sys.argv[1])) if x["env"] == "walker-run" and x["batch"] == 1]
    print("graphs" if r and r[0]["env_steps_per_s"] > 1.3 * 95.5 else "default")
except Exception:
    print("default")
PY
)
echo "suite flags: $best"
[ "$best" = graphs ] && export XLA_FLAGS="$graphs"
timeout 360 python -m experiments.bench_suite --env walker-run --runs 1 --chunks 1 \
  --brax-steps 2000 --out "$out/suite_n1.jsonl" > "$out/suite_n1.log" 2>&1
echo "bench_suite: rc=$?"
grep '^{' "$out/suite_n1.log" | cut -c1-400
