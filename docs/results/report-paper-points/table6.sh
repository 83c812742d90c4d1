#!/bin/bash
# Table VI of the nn-paper set, one submodel after another, each waiting for its dataset
cd "$(dirname "$0")/../../.."  # the repository root
MIN=${MIN:-8}  # minutes per split
OUT=${OUT:-results/report-paper-points}  # one folder per submodel under it
for k in "$@"; do
  kk=$(printf %02d $k)
  while ! .venv/bin/python -c "
import sys; from sca_gym.dataset import load_dataset
d = load_dataset('data/train-paper/sm$kk'); sys.exit(len(d.features) < d.config.size)" 2>/dev/null; do sleep 30; done
  .venv/bin/sca-gym report --recipe models/icub_v2_5/recipe-paper.json --set nn-paper \
     --submodels $k --max-minutes $MIN --out $OUT/sm$k || exit 1
  date
done
