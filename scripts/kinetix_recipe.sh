#!/usr/bin/env bash
# One Kinetix level's seeds by the recipe its profile names (rapac_rl/profiles.py, `demonstrator`):
# scripts/kinetix_teacher.sh where its bases clone a teacher, scripts/kinetix_protocol3.sh where
# they clone the expert. Every step resumes where it stopped; rerun the same command after an
# interruption. python -m rapac_rl.cli.kinetix_headline then shows the level beside the others.
set -euo pipefail
if [[ $# -lt 1 || $1 == -h || $1 == --help ]]; then
    cat <<USAGE
usage: scripts/kinetix_recipe.sh LEVEL [SEED ...]

  LEVEL   a Kinetix level, e.g. catapult (python -m rapac_rl.cli.profile kinetix/LEVEL demonstrator
          names its recipe: teacher or expert)
  SEED    training seeds (default: 0 1 2)

The environment passes on to the recipe's script (its --help lists what it reads).
USAGE
    [[ $# -ge 1 ]]; exit $?
fi
level=$1
recipe=$(python -m rapac_rl.cli.profile "kinetix/$level" demonstrator) || exit 2
case $recipe in
    teacher) exec "$(dirname "$0")/kinetix_teacher.sh" "$@" ;;
    expert) exec "$(dirname "$0")/kinetix_protocol3.sh" "$@" ;;
    *) echo "error: kinetix/$level's profile names the demonstrator '$recipe'; this script runs teacher or expert" >&2
       exit 2 ;;
esac
