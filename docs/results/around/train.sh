#!/bin/bash
# sm2 points network with capsule-axis inputs on several parts: OUT DATA...
OUT=$1; shift
cd /work/main
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('results/caps/recipe-caps.json'))['sets']['nn-1cm']['point_pairs_of']['2']))")
exec .venv/bin/sca-gym train --submodel 2 --method nn-points --point-pairs "${PAIRS[@]}" --data "$@" --margin 0.01 --threads 1 --quiet --hidden 64 32 16 --max-minutes 150 --out $OUT
