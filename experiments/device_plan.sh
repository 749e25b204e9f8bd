#!/usr/bin/env bash
# The device measurements still owed, in stages that each fit one 10-minute
# device call (start the command with `source .whl/install.sh && `):
#   bash experiments/device_plan.sh envs-fast "$OUT"      # issues 3, 4: every JAX env, batch 1/32/256/4096, physics=fast
#   bash experiments/device_plan.sh envs-faithful "$OUT"  # issue 3: the twelve DM Control tasks, physics=faithful
#   bash experiments/device_plan.sh walker32 "$OUT"       # issue 2: walker-run N = 32 alone (~150 s)
#   bash experiments/device_plan.sh walker "$OUT"         # issue 6: walker-run traces at batch 1 and 64, scan vs early-exit line search
#   bash experiments/device_plan.sh bf16 "$OUT"           # issue 6: walker-run N = 64 phases, matmul_dtype float32 vs bfloat16 (~500 s)
#   bash experiments/device_plan.sh phases "$OUT"         # issue 6: env, reset, collect, learn, chunk timed apart (walker N = 1, 8, 64)
#   bash experiments/device_plan.sh phases-cheetah "$OUT" # issue 6: the same, cheetah-run N = 1, reset_every 1 vs 10
#   bash experiments/device_plan.sh suite ENV "$OUT"      # issue 6: the N = 1 pair with Brax, then N = 64, 8, 32
#   bash experiments/device_plan.sh collect-trace "$OUT"  # issue 6: walker-run traces, env at batch 1 against a chunk at N = 1 (~250 s)
#   bash experiments/device_plan.sh brax-buffer "$OUT"    # issue 6: Brax SAC on mobile-robot, 100k against 1M buffer rows (~200 s)
# Measured so far: envs-fast (session 5), walker32 (session 6), envs-faithful
# (session 7, H200); session 8 (H200): walker phases at N = 1 and 64 (bf16's
# float32 row), the mobile-robot suite at N = 1 (with Brax) and 64, its bf16
# phases at N = 64, cheetah's phases with reset_every 1. Session 9: cheetah's
# phases with reset_every 10 (H200, another lease); on one H100 the cheetah
# suite at N = 1 (Brax in its own call: with rcjax's N = 1 first it needs
# more than 280 s), 8, 32, 64 and mobile-robot at N = 1, 8, 32, 64. Session
# 10: none (twelve calls: two machines taken back mid-call, none other
# started). Session 11: none (no machine started in 17 calls). Session 12:
# none (nine calls, 17:09-19:28 UTC: eight found no machine, one refused).
# Session 13: none (17 calls, 20:11-22:22 UTC: eight found no machine, one
# of them for an H100; eight refused; the last found too little time left).
# Session 14: none (12 calls, 23:14-01:03 UTC, on both kinds: none found a
# machine; 1,441 s of the 1,800 s budget went on the attempts). Session 15:
# none (19 calls, 02:31-03:45 UTC: 15 found no machine, 3 refused; the one
# machine that started ran on a new checkout without `.whl`, built after).
# Session 16: none (14 calls, 05:08-07:04 UTC, on both kinds: 11 found no
# machine, 3 refused; 1,471 s of the 1,800 s budget went on the attempts).
# Owed, in this order (a call of ~300 s at most each, as a call the pool
# takes back returns nothing: twice in session 5, twice in 7, twice in 10):
#   collect-trace (new in session 10, ~250 s: the chunk's device ops and host
#   copies per step against the env's), brax-buffer (new in session 14,
#   ~200 s), phases-cheetah (both reset_every on one lease, ~300 s), RUNS=1 phases
#   (its collection with uniform actions, new in session 9: is walker's
#   collect - env of 1.05 ms at N = 1 the policy or the loop's own?),
#   walker (~380 s), RUNS=8 phases. (bf16 on walker: both dtypes need
#   ~500 s; its learner is 3.2 % of an agent-step at N = 64, so it can gain
#   at most that.)
# Each stage writes its results as it goes, so a cut stage keeps what it measured.
# BATCHES (env stages), RUNS (phases, suite) and RESET_EVERY (phases-cheetah)
# split a stage into shorter calls;
# BRAX=0 leaves Brax out of a suite call.
set -u
stage=${1:?stage}
shift
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
dmc="pendulum-swingup walker-run walker-walk cheetah-run reacher-easy reacher-hard finger-spin
     finger-turn-easy finger-turn-hard ball_in_cup-catch fish-upright fish-swim"
case $stage in
  envs-fast)
    out=${1:?out}
    # shellcheck disable=SC2086
    timeout 540 python -m experiments.bench_envs --env $dmc mobile-robot --batch ${BATCHES:-1 32 256 4096} \
      --steps 100 --physics fast --compile-threads 16 --out "$out/envs_fast.json" \
      > "$out/envs_fast.log" 2>&1
    echo "bench_envs fast: rc=$?"; tail -60 "$out/envs_fast.log" | grep -v '^{' ;;
  envs-faithful)
    out=${1:?out}
    # shellcheck disable=SC2086
    timeout 540 python -m experiments.bench_envs --env $dmc --batch ${BATCHES:-1 32 256 4096} \
      --steps 100 --physics faithful --compile-threads 16 --out "$out/envs_faithful.json" \
      > "$out/envs_faithful.log" 2>&1
    echo "bench_envs faithful: rc=$?"; tail -55 "$out/envs_faithful.log" | grep -v '^{' ;;
  walker32)
    out=${1:?out}
    timeout 200 python -m experiments.bench_suite --env walker-run --runs 32 --chunks 1 \
      --no-brax --out "$out/suite_walker_n32.jsonl" > "$out/suite_walker_n32.log" 2>&1
    echo "suite N=32: rc=$?"; grep -h '"kind": "rcjax"' "$out/suite_walker_n32.log" | cut -c1-400 ;;
  bf16)
    out=${1:?out}
    timeout 560 python -m experiments.bench_phases --env walker-run --runs 64 --repeats 1 \
      --matmul-dtype float32 bfloat16 --out "$out/phases_walker_bf16.json" \
      > "$out/phases_walker_bf16.log" 2>&1
    echo "phases bf16: rc=$?"; tail -5 "$out/phases_walker_bf16.log" ;;
  walker)
    out=${1:?out}
    for b in 1 64; do  # where a step's time goes, alone and vmapped
      mkdir -p "$out/profile_b$b"
      timeout 100 python -m experiments.profile_step --what env --env walker-run --batch $b \
        --steps 5 --physics fast --out-dir "$out/profile_b$b" > "$out/profile_b$b.log" 2>&1
      echo "profile batch $b: rc=$?"; head -1 "$out/profile_b$b.log" | cut -c1-600
    done
    # MJX's scan line search against the early exit (same iterates), on the GPU
    timeout 180 python -m experiments.bench_envs --env walker-run cheetah-run --batch 1 64 \
      --steps 100 --physics faithful fast --line-search scan early_exit --compile-threads 16 \
      --out "$out/envs_line_search.json" > "$out/envs_line_search.log" 2>&1
    echo "line search: rc=$?"
    tail -18 "$out/envs_line_search.log" ;;
  phases)
    out=${1:?out}
    # shellcheck disable=SC2086
    timeout 400 python -m experiments.bench_phases --env walker-run --runs ${RUNS:-1 8 64} --repeats 1 \
      --out "$out/phases_walker.json" > "$out/phases_walker.log" 2>&1
    echo "phases walker: rc=$?"; tail -6 "$out/phases_walker.log" ;;
  collect-trace)
    out=${1:?out}
    # what the chunk runs per step that the env alone does not (walker, N = 1)
    timeout 120 python -m experiments.profile_step --what env --env walker-run --batch 1 \
      --steps 50 --physics fast --out-dir "$out/trace" > "$out/trace_env.log" 2>&1
    echo "env trace: rc=$?"; grep -m1 "^{" "$out/trace_env.log" | cut -c1-700
    timeout 200 python -m experiments.profile_step --what chunk --env walker-run --runs 1 \
      --chunk-steps 50 --physics fast --out-dir "$out/trace" > "$out/trace_chunk.log" 2>&1
    echo "chunk trace: rc=$?"; grep -m1 "^{" "$out/trace_chunk.log" | cut -c1-700 ;;
  phases-cheetah)
    out=${1:?out}
    # the reset pool refilled every chunk (as before session 5) against every 10
    # shellcheck disable=SC2086
    timeout 300 python -m experiments.bench_phases --env cheetah-run --runs 1 --repeats 1 \
      --reset-every ${RESET_EVERY:-1 10} --out "$out/phases_cheetah.json" > "$out/phases_cheetah.log" 2>&1
    echo "phases cheetah: rc=$?"; tail -4 "$out/phases_cheetah.log" ;;
  suite)
    env=${1:?env}; out=${2:?out}
    brax=(--brax-steps 2000); [ "${BRAX:-1}" = 0 ] && brax=(--no-brax)
    # shellcheck disable=SC2086
    timeout 560 python -m experiments.bench_suite --env "$env" --runs ${RUNS:-1 64 8 32} --chunks 1 \
      "${brax[@]}" --out "$out/suite_$env.jsonl" > "$out/suite_$env.log" 2>&1
    echo "suite $env: rc=$?"; tail -12 "$out/suite_$env.log" | grep -v '^{' ;;
  brax-buffer)
    out=${1:?out}
    # Is Brax's 2.3 ms per mobile-robot agent-step its buffer? Its insert
    # returns the whole buffer from a lax.cond (the roll); if the GPU copies
    # it each step, the step time follows the capacity.
    for cap in 100000 1000000; do
      timeout 150 python -m experiments.bench_brax_sac --env mobile-robot --steps 2000 \
        --max-replay $cap --out "$out/brax_mobile_$cap.json" > "$out/brax_mobile_$cap.log" 2>&1
      echo "brax max_replay $cap: rc=$?"
      grep -m1 "^{" "$out/brax_mobile_$cap.log" | grep -o '"agent_steps_per_s": [0-9.]*'
    done ;;
  *) echo "unknown stage $stage; allowed: envs-fast, envs-faithful, walker32, walker, bf16, phases, phases-cheetah, collect-trace, suite, brax-buffer" >&2; exit 2 ;;
esac
