#!/bin/bash
# paper-geometry training sets with recipe-paper.json's options, grown in order (K:SIZE ...); resumable
cd "$(dirname "$0")/../../.."  # the repository root
for spec in "$@"; do
  k=${spec%%:*}; n=${spec##*:}
  .venv/bin/sca-gym dataset --submodel $k --size $n --seed 0 --margin 0.001 --near-band 0.049 \
     --geometry paper --workers 2 --quiet --out data/train-paper/sm$(printf %02d $k) || exit 1
  date
done
