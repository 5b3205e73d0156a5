#!/usr/bin/env bash
# Served (wall-clock at CONTROL_HZ, latency injected by the proxy) against simulated (TraceDelay
# replaying each served cell's measured round trips), Naive and RAPAC-DP on
# kinetix/cartpole_thrust from the shipped checkpoints, at two latency settings.
# Writes results/remote/<setting>/{served,simulated}/results.json and the traces;
# resumable (finished cells are skipped). See docs/remote.md.
set -euo pipefail
EPISODES=${EPISODES:-50}
NUM_ENVS=${NUM_ENVS:-10}
CONTROL_HZ=${CONTROL_HZ:-10}
OUT=${OUT:-results/remote}
CKPT=pretrained/kinetix_cartpole_thrust/seed0
pids=()
cleanup() { for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done; }
trap cleanup EXIT

python -m rapac_rl.serve --checkpoint $CKPT/base/final.pt --port 8601 & pids+=($!)
python -m rapac_rl.serve --checkpoint $CKPT/rapac/final.pt --port 8602 & pids+=($!)

# setting  one-way delay  jitter  distribution  expected delay: naive rapac
while read -r setting delay jitter distribution naive_d rapac_d; do
    python -m rapac_rl.cli.latency_proxy --target 127.0.0.1:8601 --port 8701 --delay-ms "$delay" \
        --jitter-ms "$jitter" --distribution "$distribution" & proxy_naive=$!
    python -m rapac_rl.cli.latency_proxy --target 127.0.0.1:8602 --port 8702 --delay-ms "$delay" \
        --jitter-ms "$jitter" --distribution "$distribution" & proxy_rapac=$!
    pids+=($proxy_naive $proxy_rapac)
    for method in naive rapac; do
        port=$([[ $method == naive ]] && echo 8701 || echo 8702)
        d=$([[ $method == naive ]] && echo "$naive_d" || echo "$rapac_d")
        python -m rapac_rl.eval --remote ws://127.0.0.1:$port --methods $method --delays "$d" \
            --episodes "$EPISODES" --num-envs "$NUM_ENVS" --control-hz "$CONTROL_HZ" --checkpoints pretrained --out "$OUT/$setting/served"
    done
    kill $proxy_naive $proxy_rapac
done <<SETTINGS
fixed30ms   30 0  uniform 1 2
pareto80ms  80 30 pareto  1 3
SETTINGS

python scripts/remote_vs_simulated.py "$OUT/fixed30ms" "$OUT/pareto80ms" --num-envs "$NUM_ENVS" \
    | tee "$OUT/comparison.txt"
