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
  RECORDS [demo_records]  action records: demos are replayed from RECORDS/<family>/<task>.npz
                      when it exists (EPISODES then defaults to its count); one is written
                      after recording where there is none
  WORKERS [1 kinetix, 2 robomimic]  expert (Kinetix) or replay (RoboMimic) processes
  BASE_STEPS [8000 kinetix, 10000 robomimic]  base optimizer steps     CKPTS [checkpoints]
  BASE_ARGS [none kinetix, "--lr 5e-4 --batch-size 128 --warmup-steps 250" robomimic]  more base
                      training flags (docs/results/robomimic.md: Diffusion Policy's 1e-4 / 256 is
                      far from done in a CPU's budget)
  STEPS [6000 kinetix, 1500 robomimic]  RAPAC and A2C2 optimizer steps RESULTS [results/<family>]
  SIZE [cpu]          base size: cpu or paper          EVAL_EPISODES [100 kinetix, 50 robomimic]
  NUM_ENVS [25 kinetix, 5 robomimic]  env copies per evaluation worker
  EVAL_WORKERS [1 kinetix, 2 robomimic]  collector processes per evaluation
  PRETRAINED [none kinetix, pretrained robomimic]  where finished trainings are exported without
                      their training state (python -m rapac_rl.export) and evaluated from; a
                      training whose export is there is not run again
  BASE_BAR [none kinetix; 0.8 can, square; 0.6 transport]  before any pathway is trained, the
                      base's delay-free Naive cell is evaluated (and kept as the sweep's cell);
                      the pipeline stops if a seed's success is below BASE_BAR (empty: no check)
  ABLATION [1]        also train and evaluate the Table I variants (rapac-lora, rapac-target)
  JOBS [1]            parallel lanes for the trainings and the evaluations (one per free core)
  COMMIT [0]          1: git-commit every exported checkpoint and every evaluated cell as it lands
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
task=$1; shift
seeds=("${@:-0}")
family=${task%%/*} name=${task#*/}
ckpts=${CKPTS:-checkpoints}
results=${RESULTS:-results/$family}
record=${RECORDS:-demo_records}/$family/$name.npz
case $family in
    kinetix)
        demos=${DEMOS:-data/demos}/$name delays=0-4 steps=${STEPS:-6000} base_steps=${BASE_STEPS:-8000}
        base_args=${BASE_ARGS:-}
        demo_args=(--episodes "${EPISODES:-500}" --save-record "$record")
        [[ -f $record ]] && demo_args=(--from-record "$record" ${EPISODES:+--episodes "$EPISODES"})
        python -m rapac_rl.demos "$task" --out "$demos" --workers "${WORKERS:-1}" "${demo_args[@]}"
        eval_episodes=${EVAL_EPISODES:-100} num_envs=${NUM_ENVS:-25} eval_workers=${EVAL_WORKERS:-1}
        pretrained=${PRETRAINED:-} base_bar=${BASE_BAR:-} ;;
    robomimic)
        demos=${DEMOS:-data/robomimic}/$name.hdf5 delays=0-7 steps=${STEPS:-1500} base_steps=${BASE_STEPS:-10000}
        base_args=${BASE_ARGS---lr 5e-4 --batch-size 128 --warmup-steps 250}
        demo_args=(--episodes "${EPISODES:-200}" --save-record "$record")
        [[ -f $record ]] && demo_args=(--from-record "$record" --workers "${WORKERS:-2}" ${EPISODES:+--episodes "$EPISODES"})
        python -m rapac_rl.envs.robomimic.record --task "$name" --out "$demos" "${demo_args[@]}"
        eval_episodes=${EVAL_EPISODES:-50} num_envs=${NUM_ENVS:-5} eval_workers=${EVAL_WORKERS:-2}
        pretrained=${PRETRAINED-pretrained} default_bar=0.8
        [[ $name == transport ]] && default_bar=0.6
        base_bar=${BASE_BAR-$default_bar} ;;
    *) echo "error: unknown task family in TASK=$task (kinetix/<level> or robomimic/<task>)" >&2; exit 2 ;;
esac
jobs=${JOBS:-1}
# commit PATH MESSAGE: with COMMIT=1, commits PATH alone (one lane at a time)
commit() {
    [[ ${COMMIT:-0} == 1 ]] || return 0
    ( flock 9; git add -- "$1" && { git diff --cached --quiet -- "$1" || git commit -q -m "$2" -- "$1"; } ) 9>"${TMPDIR:-/tmp}/pipeline_commit.lock"
}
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
seed_dir() { echo "${task//\//_}/seed$1"; }
ckpt_dir() { echo "$ckpts/$(seed_dir "$1")"; }
evaluated=${pretrained:-$ckpts}
# train SEED TRAINED ARGS...: trains SEED's TRAINED (base, rapac, ...) unless its export exists, then exports it
train() { local seed=$1 trained=$2; shift 2
    local out; out=$(ckpt_dir "$seed")/$trained
    [[ -n $pretrained && -f $pretrained/$(seed_dir "$seed")/$trained/final.pt ]] && return 0
    python -m rapac_rl.train "$@" --task "$task" --demos "$demos" --seed "$seed" --out "$out" --no-progress
    if [[ -n $pretrained ]]; then
        local dest=$pretrained/$(seed_dir "$seed")/$trained/final.pt
        python -c "import sys; from rapac_rl.export import export_checkpoint; export_checkpoint(*sys.argv[1:])" \
            "$out/final.pt" "$dest"
        commit "$dest" "$task seed $seed: $trained checkpoint (scripts/pipeline.sh)"
    fi
}
base_of() { echo "$evaluated/$(seed_dir "$1")/base/final.pt"; }
# shellcheck disable=SC2086  # base_args is a list of flags
train_base() { train "$1" base base --size "${SIZE:-cpu}" --steps "$base_steps" $base_args; }
train_pathway() {  # SEED:KIND, KIND one of full, a2c2, lora, target
    local seed=${1%%:*} kind=${1#*:}
    case $kind in
        a2c2) train "$seed" a2c2 a2c2 --base "$(base_of "$seed")" --steps "$steps" ;;
        full) train "$seed" rapac rapac --base "$(base_of "$seed")" --variant full --steps "$steps" ;;
        *) train "$seed" "rapac-$kind" rapac --base "$(base_of "$seed")" --variant "$kind" --steps "$steps" ;;
    esac
}
kinds=(full a2c2) methods=(naive rtc a2c2 rapac)
[[ ${ABLATION:-1} == 1 ]] && kinds+=(lora target) methods+=(rapac-lora rapac-target)
pathways=()
for seed in "${seeds[@]}"; do for kind in "${kinds[@]}"; do pathways+=("$seed:$kind"); done; done
seed_list=$(IFS=,; echo "${seeds[*]}")
evaluate() { python -m rapac_rl.eval --task "$task" --seeds "$seed_list" --episodes "$eval_episodes" \
    --num-envs "$num_envs" --workers "$eval_workers" --checkpoints "$evaluated" --out "$results" "$@"; }
evaluate_cell() {  # METHOD:DELAY
    evaluate --methods "${1%%:*}" --delays "${1#*:}"
    commit "$results/results.json" "$task seeds $seed_list: ${1%%:*} at d = ${1#*:} (scripts/pipeline.sh)"
}
run_lanes train_base "${seeds[@]}"
if [[ -n $base_bar ]]; then
    evaluate_cell naive:0
    python - "$results/results.json" "$task" "$base_bar" "${seeds[@]}" <<'PY'
import json, sys
path, task, bar, seeds = sys.argv[1], sys.argv[2], float(sys.argv[3]), [int(s) for s in sys.argv[4:]]
found = {r["seed"]: r for r in json.load(open(path))
         if r["task"] == task and r["method"] == "naive" and r["delay"] == 0}
low = [f"seed {s}: {found[s]['success_rate']:.3f} of {found[s]['episodes']} episodes" for s in seeds
       if found[s]["success_rate"] < bar]
if low:
    sys.exit(f"error: the {task} base is below BASE_BAR={bar} delay-free ({'; '.join(low)}); "
             "improve the base (docs/results/robomimic.md) before training pathways")
PY
fi
run_lanes train_pathway "${pathways[@]}"
cells=()
for d in $(python -c "from rapac_rl.eval import parse_int_list; print(*parse_int_list('$delays'))"); do
    for m in "${methods[@]}"; do cells+=("$m:$d"); done
done
run_lanes evaluate_cell "${cells[@]}"
# every cell is in results.json now: these print the tables and write the plots
evaluate --methods naive,rtc,a2c2,rapac --delays "$delays"
[[ ${ABLATION:-1} == 1 ]] && evaluate --ablation --delays "$delays"
echo "done: $task seeds $seed_list -> $results/results.json"
