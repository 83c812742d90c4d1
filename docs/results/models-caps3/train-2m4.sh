#!/bin/bash
# one nn-3cm points network with capsule axes on the 2.4M records: K
K=$1
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-3cm']['point_pairs_of']['$K']))")
exec .venv/bin/sca-gym train --submodel $K --method nn-points --point-pairs "${PAIRS[@]}" --data data/train-2m4/sm0$K --margin 0.03 --threads 1 --quiet --hidden 64 32 16 --max-minutes 150 --out results/caps3/nn-3cm-2m4
