#!/bin/bash
# the 3 cm set's network of 2 on capsule axes, on the 1 cm set's parts of 2 (1.2M uniform,
# 300k around the plain pick-up IK, 100k around the learned IK's contacts): OUT
OUT=$1
cd "$(dirname "$0")/../../.."
mapfile -t PAIRS < <(.venv/bin/python -c "import json;print('\n'.join(json.load(open('models/icub_v2_5/recipe.json'))['sets']['nn-1cm']['point_pairs_of']['2']))")
exec .venv/bin/sca-gym train --submodel 2 --method nn-points --point-pairs "${PAIRS[@]}" --data data/train-1m2/sm02 data/around-pickup/sm02 data/around-learned-caps2/sm02 --margin 0.03 --threads 1 --quiet --hidden 64 32 16 --max-minutes 150 --out $OUT
