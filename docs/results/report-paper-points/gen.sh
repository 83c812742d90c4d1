#!/bin/bash
# paper-geometry training sets (recipe-paper options), grown in order; resumable
cd /work/main
for spec in "$@"; do
  k=${spec%%:*}; n=${spec##*:}
  .venv/bin/sca-gym dataset --submodel $k --size $n --seed 0 --margin 0.001 --near-band 0.049 \
     --geometry paper --workers 2 --quiet --out data/train-paper/sm$(printf %02d $k) || exit 1
  date
done
