#!/bin/bash
# one nn-1cm points network with capsule axes on the 4.8M records: K [MAX_MINUTES]
K=$1
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-1cm']['point_pairs_of']['$K']))")
exec .venv/bin/sca-gym train --submodel $K --method nn-points --point-pairs "${PAIRS[@]}" --data data/train-4m8/sm0$K --margin 0.01 --threads 1 --quiet --hidden 64 32 16 --max-minutes ${2:-150} --out results/caps/nn-1cm-4m8
