"""One-off: are the hand's bounding-box corners the right points? (docs/accuracy-study.md)

    python docs/results/hand-points-trial/trial.py K N MINUTES HIDDEN POINTS

Trains a tanh network (HIDDEN, seed 0, at most MINUTES) on the first N records of
data/train-1m2/smKK (whose first 600k are the recipe's data/train/smKK), on the
submodel's joints plus all the distances between the points of its two limbs, min-max
scaled on the training records. POINTS says which points each limb carries besides its
five axis points (three frame origins, two link midpoints; sca_gym.link_points):

* ``corners``: the 8 corners of the distal mesh's bounding box (what ships; 13 x 13);
* ``surfaceM``: M centres of k-means (seed 0) of 20000 points sampled on the distal
  mesh's surface, in its frame;
* ``bothM``: the corners and the M centres;
* ``shipped``: the 48 distances of the shipped 1 cm network of K (the recipe's
  ``point_pairs_of``), not all of them.

A suffix ``+caps`` appends the distances between capsule axes: per limb, three segments
(upper arm, forearm, hand; thigh, shin, foot) along each link mesh's principal axis,
between the extreme projections of its vertices; all 3 x 3 segment pairs of the two limbs
(closest points of two segments, clamped). A suffix ``+expS`` feeds every distance d
(metres) through exp(-d / S) before the min-max scaling, which spreads the first
centimetres of clearance over the inputs' range and flattens the far ones.

Scores on the committed held-out sets, written into trial-smKK.json beside this file
under "N/HIDDEN/POINTS".
"""
import json
import os
import sys
import time

import numpy as np
import torch
from scipy.cluster.vq import kmeans2

from sca_gym.dataset import load_dataset
from sca_gym.dataset.sampler import submodel_postures
from sca_gym.geometry import load_link_geometry
from sca_gym.learning.metrics import confusion
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.link_points import GROUP_LIMB, LIMBS, LimbPoint, PointDistances, limb_points
from sca_gym.robot import ICub
from sca_gym.submodels import submodel

K, N, MINUTES = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
HIDDEN = tuple(int(v) for v in sys.argv[4].split(","))
POINTS, *SUFFIXES = sys.argv[5].split("+")
CAPS = "caps" in SUFFIXES
EXP = next((float(x[3:]) for x in SUFFIXES if x.startswith("exp")), None)
HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, f"trial-sm{K:02d}.json")
robot, sm = ICub(), submodel(K)
torch.set_num_threads(1)


def limb(side: str, kind: str) -> tuple[LimbPoint, ...]:
    shipped = limb_points(robot, side, kind)
    axis, corners = shipped[:5], shipped[5:]
    if POINTS in ("corners", "shipped"):
        return shipped
    m = int(POINTS.lstrip("surfaceboth"))
    link = f"{side}_{LIMBS[kind][2]}"
    mesh = load_link_geometry(robot, links=[link])[link].trimesh()
    samples = np.asarray(mesh.sample(20000, seed=0))
    centres, _ = kmeans2(samples, m, seed=0, minit="++")
    extra = tuple(LimbPoint(f"{link}:c{i}", link, tuple(map(float, c)))
                  for i, c in enumerate(centres))
    return axis + (corners if POINTS.startswith("both") else ()) + extra


SEGMENT_LINKS = {"arm": ("upper_arm", "forearm", "hand"), "leg": ("upper_leg", "lower_leg", "foot")}


def segments(side: str, kind: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for name in SEGMENT_LINKS[kind]:
        link = f"{side}_{name}"
        v = load_link_geometry(robot, links=[link])[link].vertices
        c = v.mean(0)
        axis = np.linalg.svd(v - c, full_matrices=False)[2][0]
        t = (v - c) @ axis
        out.append((link, c + t.min() * axis, c + t.max() * axis))
    return out


def segment_distance(p0, p1, q0, q1):
    """Distance between segments p0-p1 and q0-q1, (N, 3) each (Ericson, 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    den = a * e - b * b
    s = np.where(den > 1e-12, np.clip((b * f - c * e) / np.maximum(den, 1e-300), 0, 1), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    return np.linalg.norm(p0 + d1 * s[:, None] - q0 - d2 * t[:, None], axis=-1)


SA, SB = (segments(*GROUP_LIMB[g]) for g in sm.link_groups)
#: the segments' ends as points of their links, read from the meshes once
ENDS = PointDistances(tuple(LimbPoint(f"{link}:{e}", link, tuple(map(float, p)))
                            for link, p0, p1 in (*SA, *SB) for e, p in ((0, p0), (1, p1))),
                      (), np.zeros((0, 2), dtype=np.int64))


def capsule_distances(q: np.ndarray) -> np.ndarray:
    sa, sb = SA, SB
    pts = ENDS.points(robot, q)
    cols = []
    for i in range(len(sa)):
        for j in range(len(sb)):
            cols.append(segment_distance(pts[:, 2 * i], pts[:, 2 * i + 1],
                                         pts[:, 2 * (len(sa) + j)], pts[:, 2 * (len(sa) + j) + 1]))
    return np.stack(cols, axis=1)


a, b = (limb(*GROUP_LIMB[g]) for g in sm.link_groups)
points = PointDistances(a, b, np.array([(i, j) for i in range(len(a)) for j in range(len(b))]))
if POINTS == "shipped":
    recipe = json.load(open("models/icub_v2_5/recipe.json"))
    points = PointDistances.named(robot, K, recipe["sets"]["nn-1cm"]["point_pairs_of"][str(K)])


def postures(x: np.ndarray) -> np.ndarray:
    return submodel_postures(robot, sm, x)


data = load_dataset(f"data/train-1m2/sm{K:02d}")
x, collided = data.features[:N].astype(np.float64), data.collided(0.01)[:N]


def features(v: np.ndarray) -> np.ndarray:
    q = postures(v)
    d = points.distances(robot, q)
    d = np.hstack([d, capsule_distances(q)]) if CAPS else d
    return d if EXP is None else np.exp(-d / EXP)


d = features(x).astype(np.float32)
dmin, dmax = d.min(0), d.max(0)


def inputs(v: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    dist = features(v) if dist is None else dist
    return np.hstack([v, (dist - dmin) / (dmax - dmin)]).astype(np.float32)


t = time.time()
net, info = train_network(inputs(x, d), collided,
                          TrainConfig(seed=0, hidden=HIDDEN, max_minutes=MINUTES))
run = {"inputs": sm.dim + d.shape[1], "distances": d.shape[1],
       "epochs": info.get("epochs"), "train_seconds": round(time.time() - t)}
for kind in ("balanced", "uniform", "rejection", "limits", "collided"):
    test = load_dataset(f"models/icub_v2_5/testsets/sm{K:02d}-{kind}.npz")
    truth = test.collided(0.01)
    gamma = net.gamma(inputs(test.features.astype(np.float64)))
    m = confusion(truth, gamma)
    run[kind] = {"accuracy": round(m["accuracy"], 4),
                 "false_free_rate": round(m["false_free_rate"], 4)}
    if kind == "balanced":
        near = (test.distance >= 0.01) & (test.distance < 0.05)
        run[kind]["near_called_free"] = round(float((gamma[near] > 0).mean()), 4)
print(sys.argv[5], {k: v for k, v in run.items()}, flush=True)
report = json.load(open(OUT)) if os.path.exists(OUT) else {"submodel": K, "runs": {}}
report["runs"][f"{N}/{'-'.join(map(str, HIDDEN))}/{sys.argv[5]}"] = run
with open(OUT + ".tmp", "w") as fh:
    json.dump(report, fh, indent=1)
os.replace(OUT + ".tmp", OUT)
