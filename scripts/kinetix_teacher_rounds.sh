#!/usr/bin/env bash
# Rounds of teacher distillation on one Kinetix level (docs/results/kinetix.md, "Teacher rounds"):
# round r records the episodes of teacher r - 1 (round 0's teacher: pretrained/kinetix_LEVEL/teacher),
# trains a student on the successful ones, and evaluates it at the paper's sampling and as a teacher
# (zero noise, a new chunk every step); that student is round r + 1's teacher.
# Every step resumes where it stopped; rerun the same command after an interruption.
set -euo pipefail

usage() {
    cat <<USAGE
usage: scripts/kinetix_teacher_rounds.sh LEVEL [ROUNDS]

  LEVEL   a Kinetix level with a committed teacher (ls pretrained/kinetix_*/teacher)
  ROUNDS  rounds to run (default: 2)

Per round r = 1..ROUNDS, into results/kinetix_teacher_rounds/LEVEL/:
  roundR.npz            the teacher's EPISODES episodes (python -m rapac_rl.demos --teacher), replayable
  roundR_student/       the student's delay-free Naive cell (EVAL_EPISODES, noise scale 1, 4 actions per chunk)
  roundR_teacher/       the same student as a teacher (noise scale 0, 1 action per chunk)
and the student, exported in float16, in pretrained/levers/teacher_rounds/LEVEL_roundR/ (the next
round's teacher).

Environment (defaults in brackets):
  EPISODES [500]  teacher episodes recorded per round
  STEPS [base.steps]  the student's optimizer steps (on the successful episodes, cloning planned_action);
                  a committed student trained for other steps stops the script
  SUCCESSFUL_ONLY [1]  1: train each student on its teacher's successful episodes; 0: on all of them
  EVAL_EPISODES [100]  episodes per cell
  COMMIT [1]      1: commit every record, student and cell as it lands
USAGE
}
[[ $# -ge 1 && $1 != -h && $1 != --help ]] || { usage; [[ $# -ge 1 ]]; exit $?; }
level=$1 rounds=${2:-2}
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "error: ROUNDS must be a positive integer, not $rounds" >&2; exit 2; }
task=kinetix/$level
teacher=pretrained/kinetix_$level/teacher/final.pt
[[ -f $teacher ]] || { echo "error: no teacher $teacher: train it first (scripts/kinetix_teacher.sh $level)" >&2; exit 2; }
results=results/kinetix_teacher_rounds/$level
source "$(dirname "$0")/commit_paths.sh"
evaluate() {  # CHECKPOINTS OUT FLAGS...: the student's delay-free Naive cell
    local checkpoints=$1 out=$2; shift 2
    python -m rapac_rl.eval --task "$task" --methods naive --delays 0 --seeds 0 --episodes "${EVAL_EPISODES:-100}" \
        --checkpoints "$checkpoints" --out "$out" "$@"
    commit_paths "$out: $task teacher rounds (scripts/kinetix_teacher_rounds.sh)" "$out"
}
steps=${STEPS:-$(python -m rapac_rl.cli.profile "$task" base.steps)}
mkdir -p "$results"
for ((round = 1; round <= rounds; round++)); do
    record=$results/round$round.npz demos=data/teacher_rounds/$level/round$round
    student_root=pretrained/levers/teacher_rounds/${level}_round$round
    student=$student_root/kinetix_$level/seed0/base/final.pt
    if [[ ! -f $record ]]; then
        python -m rapac_rl.demos "$task" --teacher "$teacher" --episodes "${EPISODES:-500}" --seed "$round" \
            --out "$demos" --save-record "$record"
        commit_paths "$record: round $round of $task's teacher rounds (scripts/kinetix_teacher_rounds.sh)" "$record"
    elif [[ ! -d $demos ]]; then
        python -m rapac_rl.demos "$task" --out "$demos" --from-record "$record"
    fi
    if [[ -f $student ]]; then
        trained=$(python -c "import sys; from rapac_rl.policies.checkpoint import read_checkpoint
print(read_checkpoint(sys.argv[1], kind='base')['train']['args']['steps'])" "$student")
        [[ $trained == "$steps" ]] || { echo "error: $student was trained for $trained steps, not STEPS=$steps;" \
            "rerun with STEPS=$trained, or remove it (git rm -r $student_root) to train it again" >&2; exit 2; }
    else
        out=checkpoints/teacher_rounds/${level}_round$round/base
        python -m rapac_rl.train base --task "$task" --demos "$demos" --action-key planned_action \
            $([[ ${SUCCESSFUL_ONLY:-1} == 1 ]] && echo --successful-only) --seed 0 --steps "$steps" --out "$out" --no-progress
        python -c "import sys; from rapac_rl.export import export_checkpoint; export_checkpoint(sys.argv[1], sys.argv[2], half=True)" \
            "$out/final.pt" "$student"
        commit_paths "$task: round $round's student (scripts/kinetix_teacher_rounds.sh)" "$student"
    fi
    [[ -f $results/round${round}_student/results.json ]] || evaluate "$student_root" "$results/round${round}_student"
    [[ -f $results/round${round}_teacher/results.json ]] || \
        evaluate "$student_root" "$results/round${round}_teacher" --noise-scale 0 --execute 1
    teacher=$student
done
