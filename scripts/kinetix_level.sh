#!/usr/bin/env bash
# One Kinetix level end to end: expert demonstrations, the base policy, RAPAC-DP (and
# its Table I variants), A2C2, then the delayed evaluation into results/kinetix/.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/kinetix_level.sh LEVEL [SEED ...]

  LEVEL   a Kinetix level, e.g. cartpole_thrust (python -c "from rapac_rl.envs import list_envs; print(list_envs())")
  SEED    training seeds (default: 0)

environment (defaults in brackets):
  EPISODES [500]     expert demonstration episodes      DEMOS [data/demos]
  BASE_STEPS [8000]  base optimizer steps               CKPTS [checkpoints]
  STEPS [6000]       RAPAC and A2C2 optimizer steps     RESULTS [results/kinetix]
  SIZE [cpu]         base size: cpu or paper            EVAL_EPISODES [100]
  ABLATION [1]       also train and evaluate the Table I variants (rapac-lora, rapac-target)
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
level=$1; shift
seeds=("${@:-0}")
task=kinetix/$level
demos=${DEMOS:-data/demos}/$level
ckpts=${CKPTS:-checkpoints}
results=${RESULTS:-results/kinetix}
steps=${STEPS:-6000}

python -m rapac_rl.demos "$task" --episodes "${EPISODES:-500}" --out "$demos"
for seed in "${seeds[@]}"; do
    dir=$ckpts/kinetix_$level/seed$seed
    train() { python -m rapac_rl.train "$@" --task "$task" --demos "$demos" --seed "$seed" --no-progress; }
    train base --out "$dir/base" --size "${SIZE:-cpu}" --steps "${BASE_STEPS:-8000}"
    train rapac --base "$dir/base/final.pt" --variant full --out "$dir/rapac" --steps "$steps"
    train a2c2 --base "$dir/base/final.pt" --out "$dir/a2c2" --steps "$steps"
    if [[ ${ABLATION:-1} == 1 ]]; then
        train rapac --base "$dir/base/final.pt" --variant lora --out "$dir/rapac-lora" --steps "$steps"
        train rapac --base "$dir/base/final.pt" --variant target --out "$dir/rapac-target" --steps "$steps"
    fi
done
seed_list=$(IFS=,; echo "${seeds[*]}")
evaluate() { python -m rapac_rl.eval --task "$task" --delays 0-4 --seeds "$seed_list" \
    --episodes "${EVAL_EPISODES:-100}" --checkpoints "$ckpts" --out "$results" "$@"; }
evaluate --methods naive,rtc,a2c2,rapac
[[ ${ABLATION:-1} == 1 ]] && evaluate --ablation
echo "done: $task seeds $seed_list -> $results/results.json"
