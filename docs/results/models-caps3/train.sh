#!/bin/bash
# one nn-3cm points network with the 1 cm set's capsule-axis names: K
K=$1
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-1cm']['point_pairs_of']['$K']))")
exec .venv/bin/sca-gym train --submodel $K --method nn-points --point-pairs "${PAIRS[@]}" --data data/train-1m2/sm0$K --margin 0.03 --threads 1 --quiet --hidden 64 32 16 --max-minutes 40 --out results/caps3/nn-3cm
