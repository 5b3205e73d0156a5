#!/usr/bin/env bash
# One Kinetix level on a teacher's demonstrations (docs/results/kinetix.md, "Teacher demonstrations"):
# the teacher is seed 0's base cloned from the MPPI expert's demonstrations (protocol 3's recipe),
# run deterministically (noise scale 0, a new chunk every step) to record demonstrations whose
# labels the state determines; every seed's base and pathways are then trained on those.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/kinetix_teacher.sh LEVEL [SEED ...]

  LEVEL   a Kinetix level with a committed record, e.g. grasp_easy (ls demo_records/kinetix/)
  SEED    training seeds (default: 0 1 2); seed 0's checkpoints are exported to pretrained/

Steps:
  1. the teacher, pretrained/kinetix_LEVEL/teacher/final.pt: if it is not committed, seed 0's base
     is trained on the expert's demonstrations (data/demos_p3/LEVEL, replayed from
     demo_records/kinetix/LEVEL.npz) into checkpoints/p3/kinetix_LEVEL/seed0/base (reused where
     it is there) for the profile's base steps, and exported there in float16;
  2. its demonstrations, data/demos_teacher/LEVEL: TEACHER_EPISODES of them, replayed from
     demo_records/teacher/kinetix/LEVEL.npz where that is committed, else recorded and committed;
  3. every seed: scripts/kinetix_protocol3.sh's seeds and tables on their successful episodes, cloning the teacher's actions
     for STUDENT_STEPS (TRAIN_ARGS="--action-key planned_action --successful-only", CKPTS=checkpoints/teacher,
     RESULTS=results/kinetix_teacher), seed 0 exported in float16 to pretrained/kinetix_LEVEL/seed0;
     then the level's tables over the seeds.

Environment (defaults in brackets):
  RERECORD [none]   N: first record the level's expert demonstrations again on the fixed port
                    (scripts/kinetix_rerecord.sh LEVEL N), as scripts/kinetix_protocol3.sh does
  TEACHER_EPISODES [200]  teacher episodes recorded
  SIZE [base_size]  the teacher's and the students' size (cpu, medium or paper; the profile's by default)
  STUDENT_STEPS [base.steps]  optimizer steps of every seed's base (the student) on the teacher's
                    episodes (the profile's, as the teacher's; hard_lunar_lander's 8000-step
                    student lost most of its teacher's success)
  COMMIT [1]        1: commit the teacher, its record, every checkpoint of seed 0 and every cell as they land

A committed pretrained/kinetix_LEVEL/seed0 that was not trained on the teacher's demonstrations
stops the script with the git rm that makes way for the new seed 0.
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
level=$1; shift
seeds=("${@:-0 1 2}")
read -ra seeds <<< "${seeds[*]}"
commit=${COMMIT:-1}
task=kinetix/$level
expert_record=demo_records/kinetix/$level.npz
[[ -f $expert_record ]] || { echo "error: no record $expert_record: LEVEL $level is not a Kinetix level with demonstrations" >&2; exit 2; }
teacher=pretrained/kinetix_$level/teacher/final.pt
record=demo_records/teacher/kinetix/$level.npz
demos=data/demos_teacher/$level
seed0=pretrained/kinetix_$level/seed0/base/final.pt
if [[ " ${seeds[*]} " == *" 0 "* && -f $seed0 ]]; then
    trained_on=$(python -c "import sys; from rapac_rl.policies.checkpoint import read_checkpoint
print(read_checkpoint(sys.argv[1], kind='base').get('train', {}).get('args', {}).get('demos', 'unknown'))" "$seed0")
    if [[ $trained_on != "$demos" ]]; then
        echo "error: $seed0 was trained on $trained_on, not the teacher's demonstrations $demos; to make way for" \
             "seed 0 on them, keep its base as the teacher and remove the rest first:" \
             "mkdir -p ${teacher%/*} && git mv $seed0 $teacher && git rm -r pretrained/kinetix_$level/seed0" >&2
        exit 2
    fi
fi
source "$(dirname "$0")/commit_paths.sh"
if [[ -n ${RERECORD:-} ]]; then COMMIT=$commit scripts/kinetix_rerecord.sh "$level" "$RERECORD"; fi
if [[ ! -f $teacher ]]; then
    python -m rapac_rl.demos "$task" --out "data/demos_p3/$level" --from-record "$expert_record"
    python -m rapac_rl.train base --task "$task" --demos "data/demos_p3/$level" --seed 0 \
        --out "checkpoints/p3/kinetix_$level/seed0/base" --no-progress ${SIZE:+--size "$SIZE"}
    python -c "import sys; from rapac_rl.export import export_checkpoint; export_checkpoint(sys.argv[1], sys.argv[2], half=True)" \
        "checkpoints/p3/kinetix_$level/seed0/base/final.pt" "$teacher"
    commit_paths "$task: the teacher, seed 0's base on the expert's demonstrations (scripts/kinetix_teacher.sh)" "$teacher"
fi
if [[ ! -f $record ]]; then
    python -m rapac_rl.demos "$task" --teacher "$teacher" --episodes "${TEACHER_EPISODES:-200}" --out "$demos" \
        --save-record "$record"
    commit_paths "$record: the teacher's demonstrations (scripts/kinetix_teacher.sh)" "$record"
fi
# the seeds as protocol 3 runs them, on the teacher's demonstrations (its re-record is done above)
env -u RERECORD ${STUDENT_STEPS:+BASE_STEPS="$STUDENT_STEPS"} COMMIT="$commit" RECORDS=demo_records/teacher DEMOS=data/demos_teacher CKPTS=checkpoints/teacher \
    RESULTS=results/kinetix_teacher TRAIN_ARGS="--action-key planned_action --successful-only" \
    scripts/kinetix_protocol3.sh "$level" "${seeds[@]}"
