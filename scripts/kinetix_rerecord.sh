#!/usr/bin/env bash
# Records a Kinetix level's expert demonstrations again on the fixed port, once: N episodes into
# data/demos_p3/LEVEL and the record demo_records/kinetix/LEVEL.npz, committed with COMMIT=1 (the
# default) together with the artifact list, docs/artifacts.md. A marker, data/demos_p3/LEVEL.rerecorded,
# keeps a rerun from recording them again.
set -euo pipefail
if [[ $# -ne 2 || $1 == -h || $1 == --help ]]; then
    echo "usage: scripts/kinetix_rerecord.sh LEVEL N   (COMMIT [1]: commit the new record)"
    [[ $# -ge 1 && ($1 == -h || $1 == --help) ]]; exit $?
fi
level=$1 episodes=$2
record=demo_records/kinetix/$level.npz
marker=data/demos_p3/$level.rerecorded
[[ -f $marker ]] && exit 0
python -m rapac_rl.demos "kinetix/$level" --episodes "$episodes" --out "data/demos_p3/$level" --workers 1 \
    --save-record "$record"
source "$(dirname "$0")/commit_paths.sh"
commit_paths "$record: recorded again on the fixed port ($episodes episodes)" "$record"
touch "$marker"
