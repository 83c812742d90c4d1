"""One-off: accuracy where the pick-up task goes. A held-out set of submodel 2 drawn
around the plain pick-up IK's postures towards 500 other boxes (seed 2; the training
anchors are seed 1's, the IK benchmark's boxes seed 0's), 6000 records:

    sca-gym pickup-postures --boxes 500 --seed 2 --mirror \
        --out results/pickup-test/anchors-500-s2.npy
    sca-gym dataset --submodel 2 --size 6000 --seed 6000 --quantize 8 \
        --around results/pickup-test/anchors-500-s2.npy --out results/pickup-test/sm02

    python docs/results/around/pickup_region.py
"""
from sca_gym.learning.evaluate import evaluate_model
from sca_gym.learning.model import load_model

for folder in ("models/icub_v2_5/nn-1cm", "results/caps/nn-1cm-1m2", "results/caps/sm02-2m4",
               "results/around/b1", "results/around/b2", "results/around/b48"):
    m = evaluate_model(load_model(folder, 2), "results/pickup-test/sm02")
    print(f"{folder:<28} accuracy {m['accuracy']:.4f}  false-free {m['false_free_rate']:.4f}"
          f"  near called free {m['by_bucket']['near']:.4f}", flush=True)
