#!/usr/bin/env bash
# One task end to end: expert demonstrations, the base policy, RAPAC-DP (and its Table I
# variants), A2C2, then the delayed evaluation into results/<family>/.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/pipeline.sh TASK [SEED ...]

  TASK    kinetix/<level> (d = 0..4) or robomimic/<can|square|transport> (d = 0..7);
          python -c "from rapac_rl.envs import list_envs; print(list_envs())" lists them
  SEED    training seeds (default: 0)

environment (defaults in brackets):
  EPISODES [500 kinetix, 200 robomimic]  expert demonstrations  DEMOS [data/demos, data/robomimic]
  RECORDS [demo_records]  Kinetix action records: demos are replayed from
                      RECORDS/kinetix/<level>.npz when it exists (EPISODES then defaults to
                      its count); it is written after recording where there is none
  WORKERS [1]         Kinetix expert processes
  BASE_STEPS [8000]   base optimizer steps             CKPTS [checkpoints]
  STEPS [6000]        RAPAC and A2C2 optimizer steps   RESULTS [results/<family>]
  SIZE [cpu]          base size: cpu or paper          EVAL_EPISODES [100 kinetix, 50 robomimic]
  NUM_ENVS [25 kinetix, 5 robomimic]  env copies per evaluation worker
  ABLATION [1]        also train and evaluate the Table I variants (rapac-lora, rapac-target)
  JOBS [1]            parallel lanes for the trainings and the evaluations (one per free core)
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
task=$1; shift
seeds=("${@:-0}")
family=${task%%/*} name=${task#*/}
ckpts=${CKPTS:-checkpoints}
results=${RESULTS:-results/$family}
steps=${STEPS:-6000}
case $family in
    kinetix)
        demos=${DEMOS:-data/demos}/$name delays=0-4
        record=${RECORDS:-demo_records}/kinetix/$name.npz
        demo_args=(--episodes "${EPISODES:-500}" --save-record "$record")
        [[ -f $record ]] && demo_args=(--from-record "$record" ${EPISODES:+--episodes "$EPISODES"})
        python -m rapac_rl.demos "$task" --out "$demos" --workers "${WORKERS:-1}" "${demo_args[@]}"
        eval_episodes=${EVAL_EPISODES:-100} num_envs=${NUM_ENVS:-25} ;;
    robomimic)
        demos=${DEMOS:-data/robomimic}/$name.hdf5 delays=0-7
        python -m rapac_rl.envs.robomimic.record --task "$name" --episodes "${EPISODES:-200}" --out "$demos"
        eval_episodes=${EVAL_EPISODES:-50} num_envs=${NUM_ENVS:-5} ;;
    *) echo "error: unknown task family in TASK=$task (kinetix/<level> or robomimic/<task>)" >&2; exit 2 ;;
esac
jobs=${JOBS:-1}
# run_lanes FUNC ITEM...: FUNC on every item, in $jobs parallel lanes (lane i: items i, i + jobs, ...)
run_lanes() {
    local fn=$1 lane i pids=(); shift
    local items=("$@")
    for ((lane = 0; lane < jobs; lane++)); do
        ( for ((i = lane; i < ${#items[@]}; i += jobs)); do "$fn" "${items[i]}"; done ) &
        pids+=($!)
    done
    for i in "${pids[@]}"; do wait "$i"; done
}
ckpt_dir() { echo "$ckpts/${task//\//_}/seed$1"; }
train() { local seed=$1; shift
    python -m rapac_rl.train "$@" --task "$task" --demos "$demos" --seed "$seed" --no-progress; }
train_base() { train "$1" base --out "$(ckpt_dir "$1")/base" --size "${SIZE:-cpu}" --steps "${BASE_STEPS:-8000}"; }
train_pathway() {  # SEED:KIND, KIND one of full, a2c2, lora, target
    local seed=${1%%:*} kind=${1#*:} dir; dir=$(ckpt_dir "$seed")
    case $kind in
        a2c2) train "$seed" a2c2 --base "$dir/base/final.pt" --out "$dir/a2c2" --steps "$steps" ;;
        full) train "$seed" rapac --base "$dir/base/final.pt" --variant full --out "$dir/rapac" --steps "$steps" ;;
        *) train "$seed" rapac --base "$dir/base/final.pt" --variant "$kind" --out "$dir/rapac-$kind" --steps "$steps" ;;
    esac
}
kinds=(full a2c2) methods=(naive rtc a2c2 rapac)
[[ ${ABLATION:-1} == 1 ]] && kinds+=(lora target) methods+=(rapac-lora rapac-target)
pathways=()
for seed in "${seeds[@]}"; do for kind in "${kinds[@]}"; do pathways+=("$seed:$kind"); done; done
run_lanes train_base "${seeds[@]}"
run_lanes train_pathway "${pathways[@]}"
seed_list=$(IFS=,; echo "${seeds[*]}")
evaluate() { python -m rapac_rl.eval --task "$task" --delays "$delays" --seeds "$seed_list" \
    --episodes "$eval_episodes" --num-envs "$num_envs" --checkpoints "$ckpts" --out "$results" "$@"; }
evaluate_method() { evaluate --methods "$1"; }
run_lanes evaluate_method "${methods[@]}"
# every cell is in results.json now: these print the tables and write the plots
evaluate --methods naive,rtc,a2c2,rapac
[[ ${ABLATION:-1} == 1 ]] && evaluate --ablation
echo "done: $task seeds $seed_list -> $results/results.json"
