#!/usr/bin/env bash
# Issue 19's redo of one Kinetix level at protocol 3 (the fixed port, the paper's sampling):
# seed 0 exported in float16 to pretrained/ (the committed weights), the other seeds' checkpoints
# kept local under checkpoints/p3, every cell of every seed into results/kinetix_protocol3/.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/kinetix_protocol3.sh LEVEL [SEED ...]

  LEVEL   a Kinetix level with a committed record, e.g. catapult (ls demo_records/kinetix/)
  SEED    training seeds (default: 0 1 2); seed 0's checkpoints are exported to pretrained/

Environment (defaults in brackets):
  RERECORD [none]   N: first record the level's demonstrations again on the fixed port (N expert
                    episodes, one worker) into demo_records/kinetix/LEVEL.npz, which is committed
                    (for the levels whose old episodes no longer end as recorded, docs/kinetix.md)
  COMMIT [1]        1: commit every checkpoint of seed 0, every cell and a new record as they land
  DEMOS, CKPTS, RESULTS [data/demos_p3, checkpoints/p3, results/kinetix_protocol3]  the seeds'
                    demonstrations, checkpoints and cells (scripts/kinetix_teacher.sh sets them;
                    RECORDS and TRAIN_ARGS pass on to scripts/pipeline.sh)

Seed 0 reuses the committed checkpoints in pretrained/kinetix_LEVEL/seed0; it stops with an error
if that base was trained for other than the profile's (or BASE_STEPS') steps.
Each seed is one scripts/pipeline.sh run (with DEMOS and CKPTS above); once every
seed is evaluated the level's tables over the seeds are printed, as docs/results/kinetix.md shows.
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
level=$1; shift
seeds=("${@:-0 1 2}")
read -ra seeds <<< "${seeds[*]}"
commit=${COMMIT:-1}
record=demo_records/kinetix/$level.npz
[[ -f $record ]] || { echo "error: no record $record: LEVEL $level is not a Kinetix level with demonstrations" >&2; exit 2; }
committed=pretrained/kinetix_$level/seed0/base/final.pt
if [[ " ${seeds[*]} " == *" 0 "* && -f $committed ]]; then  # seed 0 reuses a committed base: it must be the profile's
    trained=$(python -c "import sys; from rapac_rl.policies.checkpoint import read_checkpoint
print(read_checkpoint(sys.argv[1], kind='base').get('train', {}).get('args', {}).get('steps', 'unknown'))" "$committed")
    wanted=${BASE_STEPS:-$(python -m rapac_rl.cli.profile "kinetix/$level" base.steps)}
    if [[ $trained != "$wanted" ]]; then
        echo "error: $committed was trained for $trained steps, not the $wanted the base trains for now; to redo" \
             "seed 0 on a new base, remove its committed checkpoints first (git rm -r pretrained/kinetix_$level/seed0)" >&2
        exit 2
    fi
fi
if [[ -n ${RERECORD:-} ]]; then COMMIT=$commit scripts/kinetix_rerecord.sh "$level" "$RERECORD"; fi
ckpts=${CKPTS:-checkpoints/p3} results=${RESULTS:-results/kinetix_protocol3}
common=(COMMIT="$commit" CKPTS="$ckpts" DEMOS="${DEMOS:-data/demos_p3}" RESULTS="$results")
for seed in "${seeds[@]}"; do
    if [[ $seed == 0 ]]; then
        env "${common[@]}" HALF=1 PRETRAINED=pretrained scripts/pipeline.sh "kinetix/$level" 0
    else
        env "${common[@]}" PRETRAINED= scripts/pipeline.sh "kinetix/$level" "$seed"
    fi
done
seed_list=$(IFS=,; echo "${seeds[*]}")
for table in "" --ablation; do
    python -m rapac_rl.eval --task "kinetix/$level" --seeds "$seed_list" --episodes 100 \
        --checkpoints "pretrained,$ckpts" --out "$results" --stored-only $table
done
