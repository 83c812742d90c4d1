#!/bin/bash
# The outputs of docs/results/around/ (one-off measurements, 2026-12-20).
cd "$(dirname "$0")/../../.."
R=docs/results/around
.venv/bin/python docs/results/points-inputs-trial/evaluate.py 2 models/icub_v2_5/nn-1cm results/caps/nn-1cm-1m2 results/around/b1 results/around/b2 results/around/b48 > $R/evaluate-sm02.txt
.venv/bin/python docs/results/models-2m4/ik_finals.py models/icub_v2_5/nn-1cm results/around/set-b1 results/around/set-b2 results/around/set-b1-s075 results/around/set-b48 > $R/ik_finals.txt
.venv/bin/python $R/slope.py 2 models/icub_v2_5/nn-1cm results/caps/nn-1cm-1m2 results/caps/sm02-2m4 results/around/b1 results/around/b2 results/around/b48 > $R/slope.txt
.venv/bin/python $R/contacts.py results/around/set-b1 > $R/contacts-b1.txt
.venv/bin/python $R/ls_proto.py models/icub_v2_5/nn-1cm 0.5 300 > $R/ls_proto.txt
.venv/bin/python $R/ls_proto.py results/around/set-b1 0.5 300 >> $R/ls_proto.txt
.venv/bin/python $R/ls_proto.py models/icub_v2_5/nn-1cm inf 300 >> $R/ls_proto.txt
.venv/bin/python $R/ls_proto.py results/around/set-b1 inf 300 >> $R/ls_proto.txt
.venv/bin/python $R/pickup_region.py >> $R/pickup_region.txt
.venv/bin/python $R/soc_proto.py models/icub_v2_5/nn-1cm 0.5 300 > $R/soc_proto.txt
.venv/bin/python $R/soc_proto.py results/around/set-b1 0.5 300 >> $R/soc_proto.txt
