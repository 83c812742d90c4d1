#!/bin/bash
# submodel 2's network on the shipped 48 distances, on several parts: OUT DATA...
OUT=$1; shift
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-1cm']['point_pairs_of']['2']))")
exec .venv/bin/sca-gym train --submodel 2 --method nn-points --point-pairs "${PAIRS[@]}" --data "$@" --margin 0.01 --threads 1 --quiet --hidden 64 32 16 --max-minutes 150 --out $OUT
