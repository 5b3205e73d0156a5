#!/usr/bin/env bash
# One task end to end: expert demonstrations, the base policy, RAPAC-DP (and its Table I
# variants), A2C2, then the delayed evaluation into results/<family>/.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/pipeline.sh TASK [SEED ...]

  TASK    kinetix/<level> or robomimic/<can|square|transport>;
          python -c "from rapac_rl.envs import list_envs; print(list_envs())" lists them
  SEED    training seeds (default: 0)

Every default below is the task family's profile (rapac_rl/profiles.py; python -m
rapac_rl.cli.profile TASK lists them); the methods trained and evaluated are the registry's
(python -m rapac_rl.eval --list-methods). Environment (defaults in brackets):
  EPISODES [demos.episodes]  expert demonstrations   DEMOS [demos.root]
  RECORDS [demo_records]  action records: demos are replayed from RECORDS/<family>/<task>.npz
                      when it exists (EPISODES then defaults to its count); one is written
                      after recording where there is none (a RoboMimic <task>_abs task replays
                      its delta task's record, with absolute actions, and records none)
  WORKERS [demos.expert_workers, demos.replay_workers]  expert or replay processes
  BASE_STEPS [base.steps]  base optimizer steps     CKPTS [checkpoints]
  BASE_ARGS [none]    more base training flags (the base's recipe is the profile's base.*:
                      docs/results/robomimic.md for RoboMimic's)
  STEPS [pathway.steps]  optimizer steps of every method trained on the base
  TRAIN_ARGS [none]   more flags of every training, the base's and the methods' (e.g.
                      "--action-key planned_action --successful-only" on a teacher's demonstrations)
  RESULTS [results/<family>]  SIZE [base_size]  base size: cpu, medium or paper
  EVAL_EPISODES [sweep.episodes]  NUM_ENVS [sweep.num_envs]  env copies per evaluation worker
  EVAL_WORKERS [sweep.workers]  collector processes per evaluation
  PRETRAINED [sweep.export_to]  where finished trainings are exported without their
                      training state (python -m rapac_rl.export) and evaluated from; a
                      training whose export is there is not run again (empty: none)
  HALF [0]            1: export the weight matrices in float16 (python -m rapac_rl.export --half,
                      half the bytes); the pathways then train on the float16 base
  BASE_BAR [sweep.base_bar]  before any pathway is trained, the base's delay-free Naive cell
                      is evaluated (and kept as the sweep's cell); the pipeline stops if a
                      seed's success is below BASE_BAR (empty: no check)
  ABLATION [1]        also train and evaluate the Table I variants (ablation_methods)
                      (the profile's sweep.also, e.g. rapac-bypass, are evaluated too)
  METHODS [all]       comma-separated: train and evaluate only these of the methods above
                      (the closing tables, which need every method, are then left out)
  JOBS [1]            parallel lanes for the trainings and the evaluations (one per free core)
  COMMIT [0]          1: git-commit every exported checkpoint (with docs/artifacts.md, which lists it)
                      and every evaluated cell as it lands
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
task=$1; shift
seeds=("${@:-0}")
family=${task%%/*} name=${task#*/}
profile=$(python -m rapac_rl.cli.profile --shell "$task" delays demos.root demos.suffix demos.episodes \
    demos.expert_workers demos.replay_workers sweep.episodes sweep.num_envs sweep.workers sweep.export_to \
    sweep.base_bar sweep.also base_size methods ablation_methods trained record_task)
eval "$profile"  # profile_<field>=<value> lines
read -ra methods <<< "$profile_methods"
compared=$(IFS=,; echo "${methods[*]}")
if [[ ${ABLATION:-1} == 1 ]]; then read -ra more <<< "$profile_ablation_methods"; methods+=("${more[@]}"); fi
read -ra more <<< "$profile_sweep_also"; methods+=("${more[@]}")
if [[ -n ${METHODS:-} ]]; then
    chosen=()
    for method in ${METHODS//,/ }; do
        [[ " ${methods[*]} " == *" $method "* ]] || { echo "error: METHODS names $method, not one of: ${methods[*]}" >&2; exit 2; }
        chosen+=("$method")
    done
    methods=("${chosen[@]}")
fi
pathways=()
for seed in "${seeds[@]}"; do
    for method in "${methods[@]}"; do
        if [[ " $profile_trained " == *" $method "* ]]; then pathways+=("$seed:$method"); fi
    done
done
ckpts=${CKPTS:-checkpoints}
results=${RESULTS:-results/$family}
record=${RECORDS:-demo_records}/$family/$profile_record_task.npz
demos=${DEMOS:-$profile_demos_root}/$name$profile_demos_suffix
if [[ -f $record ]]; then
    demo_args=(--from-record "$record" --workers "${WORKERS:-$profile_demos_replay_workers}"
               ${EPISODES:+--episodes "$EPISODES"})
else
    demo_args=(--episodes "${EPISODES:-$profile_demos_episodes}" --save-record "$record")
    if [[ -n $profile_demos_expert_workers ]]; then demo_args+=(--workers "${WORKERS:-$profile_demos_expert_workers}"); fi
fi
python -m rapac_rl.demos "$task" --out "$demos" "${demo_args[@]}"
eval_episodes=${EVAL_EPISODES:-$profile_sweep_episodes} num_envs=${NUM_ENVS:-$profile_sweep_num_envs}
eval_workers=${EVAL_WORKERS:-$profile_sweep_workers}
pretrained=${PRETRAINED-$profile_sweep_export_to} base_bar=${BASE_BAR-$profile_sweep_base_bar} base_args=${BASE_ARGS:-}
jobs=${JOBS:-1}
# commit PATH MESSAGE: with COMMIT=1, commits PATH alone (one lane at a time); a checkpoint exported
# under pretrained/ comes with the artifact list that names it (docs/artifacts.md, scripts/artifacts.py)
commit() {
    [[ ${COMMIT:-0} == 1 ]] || return 0
    local paths=("$1")
    ( flock 9
      if [[ $1 == pretrained/* && -f scripts/artifacts.py ]]; then
          python scripts/artifacts.py > docs/artifacts.md.tmp && mv docs/artifacts.md.tmp docs/artifacts.md
          paths+=(docs/artifacts.md)
      fi
      git add -- "${paths[@]}" && { git diff --cached --quiet -- "${paths[@]}" || git commit -q -m "$2" -- "${paths[@]}"; }
    ) 9>"${TMPDIR:-/tmp}/pipeline_commit.lock"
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
# train SEED FOLDER ARGS...: trains SEED's FOLDER (base, rapac, ...) unless its export exists, then exports it
train() { local seed=$1 trained=$2; shift 2
    local out; out=$(ckpt_dir "$seed")/$trained
    [[ -n $pretrained && -f $pretrained/$(seed_dir "$seed")/$trained/final.pt ]] && return 0
    # shellcheck disable=SC2086  # TRAIN_ARGS is a list of flags
    python -m rapac_rl.train "$@" --task "$task" --demos "$demos" --seed "$seed" --out "$out" --no-progress ${TRAIN_ARGS:-}
    if [[ -n $pretrained ]]; then
        local dest=$pretrained/$(seed_dir "$seed")/$trained/final.pt
        python -c "import sys; from rapac_rl.export import export_checkpoint; export_checkpoint(*sys.argv[1:3], half=sys.argv[3] == '1')" \
            "$out/final.pt" "$dest" "${HALF:-0}"
        commit "$dest" "$task seed $seed: $trained checkpoint (scripts/pipeline.sh)"
    fi
}
base_of() { echo "$evaluated/$(seed_dir "$1")/base/final.pt"; }
# shellcheck disable=SC2086  # base_args is a list of flags
train_base() { train "$1" base base --size "${SIZE:-$profile_base_size}" ${BASE_STEPS:+--steps "$BASE_STEPS"} $base_args; }
train_pathway() {  # SEED:METHOD, a method that trains its own checkpoint on the base
    local seed=${1%%:*} method=${1#*:}
    train "$seed" "$method" "$method" --base "$(base_of "$seed")" ${STEPS:+--steps "$STEPS"}
}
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
for d in $profile_delays; do
    for m in "${methods[@]}"; do cells+=("$m:$d"); done
done
run_lanes evaluate_cell "${cells[@]}"
if [[ -n ${METHODS:-} ]]; then echo "done: $task seeds $seed_list, methods $METHODS -> $results/results.json"; exit 0; fi
# every cell is in results.json now: these print the tables and write the plots
delay_list=${profile_delays// /,}
evaluate --methods "$compared" --delays "$delay_list"
[[ ${ABLATION:-1} == 1 ]] && evaluate --ablation --delays "$delay_list"
echo "done: $task seeds $seed_list -> $results/results.json"
