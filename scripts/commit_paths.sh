# commit_paths MESSAGE PATH...: with COMMIT=1 (the default), commits the paths alone, one writer at a
# time; a path under pretrained/ or demo_records/ comes with the artifact list (docs/artifacts.md).
# Sourced by scripts/kinetix_teacher.sh, scripts/kinetix_teacher_rounds.sh and scripts/kinetix_rerecord.sh.
commit_paths() {
    [[ ${COMMIT:-1} == 1 ]] || return 0
    local message=$1; shift
    ( flock 9
      if [[ $1 == pretrained/* || $1 == demo_records/* ]]; then
          python scripts/artifacts.py > docs/artifacts.md.tmp && mv docs/artifacts.md.tmp docs/artifacts.md
          set -- "$@" docs/artifacts.md
      fi
      git add -- "$@" && { git diff --cached --quiet -- "$@" || git commit -q -m "$message" -- "$@"; }
    ) 9>"${TMPDIR:-/tmp}/pipeline_commit.lock"
}
