#!/bin/bash
# submodel 2's network on the 48 distances and the 9 capsule axes of the left arm and
# leg, on several parts: OUT DATA...
OUT=$1; shift
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-1cm']['point_pairs_of']['2']))")
for a in upper_arm forearm hand; do for b in upper_leg lower_leg foot; do PAIRS+=("l_$a:axis|l_$b:axis"); done; done
exec .venv/bin/sca-gym train --submodel 2 --method nn-points --point-pairs "${PAIRS[@]}" --data "$@" --margin 0.01 --threads 1 --quiet --hidden 64 32 16 --max-minutes 150 --out $OUT
