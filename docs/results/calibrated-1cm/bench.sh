#!/bin/bash
# The 1 cm set with Gamma's zero moved to a 1.8 % false-free rate (sca-gym calibrate into
# results/models/nn-1cm) against the trained set it came from, benchmark by benchmark,
# one after the other on the same machine: BEFORE=trained folder AFTER=calibrated folder
cd "$(dirname "$0")/../../.."  # the repository root
BEFORE=${BEFORE:-models/icub_v2_5/nn-1cm}
AFTER=${AFTER:-results/models/nn-1cm}
OUT=docs/results/calibrated-1cm
S=.venv/bin/sca-gym
set -e
for tag in trained calibrated; do
  [ $tag = trained ] && M=$BEFORE || M=$AFTER
  [ -e $OUT/ik-$tag.json ] || $S bench ik --models $M --quiet --out $OUT/ik-$tag.json > $OUT/ik-$tag.txt
  [ -e $OUT/plan-$tag/plan.json ] || $S bench plan --models $M --configs learned learned-guided \
      --runs 3 --time 5 --quiet --out-dir $OUT/plan-$tag > $OUT/plan-$tag.txt
  [ -e $OUT/plan-near-$tag/plan.json ] || $S bench plan --models $M --configs learned hybrid \
      --queries models/icub_v2_5/near_contact_queries.json --runs 3 --time 5 --quiet \
      --out-dir $OUT/plan-near-$tag > $OUT/plan-near-$tag.txt
  [ -e $OUT/env-$tag.json ] || $S bench env --models $M --margin 1cm --episodes 20 --quiet \
      --out $OUT/env-$tag.json > $OUT/env-$tag.txt
  date
done
