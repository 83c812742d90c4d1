"""The shipped models' tables: held-out metrics beside the paper's Table VI, and the
validity margins on Gamma that the planners choose from."""

from __future__ import annotations

import os

import numpy as np

from ..dataset import load_dataset
from ..submodels import SUBMODELS
from .evaluate import evaluate_boundary, gamma_margin_rates
from .paper import TABLE_VI, paper_row
from .recipe import judges

_KINDS = ("balanced", "uniform", "rejection", "limits", "collided")


def _cell(v, digits: int = 4) -> str:
    return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.{digits}f}"


def testsets_folder(boundary) -> str:
    """The held-out sets beside a model set: ``testsets`` for the exact meshes,
    ``testsets-<geometry>`` for another ground-truth geometry (as ``sca-gym rebuild``
    writes them); for a set with none beside it (a copy under ``results/``, say), the
    shipped ones of its robot."""
    from ..collision_pairs import model_dir

    name = "testsets" + ("" if boundary.geometry == "exact" else f"-{boundary.geometry}")
    beside = os.path.join(os.path.dirname(boundary.folder), name)
    return beside if os.path.isdir(beside) else os.path.join(model_dir(boundary.robot), name)


def models_table(boundary) -> str:
    """Markdown: per submodel its network, the committed held-out sets' accuracy, TPR,
    TNR, the near bucket called free (1 to 5 cm), the rejection-sampled accuracy, the
    false-free rates of uniform postures (on the ``collided`` set, uniform postures
    drawn until 5000 collide, where there is one; else on the uniform set's collided
    records, 110 to 17,000 of them) and of the joint-limit set (half the joints at a
    limit, where saturating policies go), and the paper's test accuracy / TNR; then the
    means. A set a card has no metrics of is judged through the set's fused Gamma."""
    testsets = testsets_folder(boundary)
    lines = ["| SM | network | params | balanced acc | TPR | TNR | near called free | "
             "rejection acc | uniform false-free | joint-limit false-free | "
             "paper acc / TNR |", "|" + "---|" * 11]
    means = []
    for sm in SUBMODELS:
        card = boundary.cards.get(sm.number)
        m = dict(card.get("metrics", {})) if card is not None else {}
        for kind in _KINDS:  # mirrored submodels, sets newer than the card
            path = os.path.join(testsets, f"sm{sm.number:02d}-{kind}.npz")
            if (kind not in m and os.path.exists(path)
                    and judges(load_dataset(path).config, boundary.margins[sm.number])):
                m[kind] = evaluate_boundary(boundary, sm.number, path,
                                            boundary.margins[sm.number])
        if card is not None:
            widths = card["architecture"].get("widths", [])
            net, params = "-".join(map(str, widths[1:-1])), str(card["n_parameters"])
            if card.get("method") == "nn-points":
                names = card["architecture"]["point_pairs"]
                axes = sum(":axis|" in n for n in names)
                net += f" + {len(names) - axes} distances" + (f" + {axes} capsule axes"
                                                              if axes else "")
        else:  # mirrored through the partner's network
            net, params = f"mirror of {sm.mirror_of}", "-"
        if boundary.margins[sm.number] != boundary.margin:
            net += f" ({100 * boundary.margins[sm.number]:g} cm net)"
        b, u, r, lim, col = (m.get(kind, {}) for kind in _KINDS)
        u = col or u  # the same rate, on more collided postures (recipe.judges: at its margin)
        near = b.get("by_bucket", {}).get("near")
        ref = paper_row(TABLE_VI, sm.number)
        means.append([b.get("accuracy", np.nan), b.get("TNR", np.nan),
                      np.nan if near is None else near, r.get("accuracy", np.nan)])
        lines.append(f"| {sm.number} | {net} | {params} | {_cell(b.get('accuracy'))} | "
                     f"{_cell(b.get('TPR'))} | {_cell(b.get('TNR'))} | {_cell(near, 3)} | "
                     f"{_cell(r.get('accuracy'))} | {_cell(u.get('false_free_rate'))} | "
                     f"{_cell(lim.get('false_free_rate'))} | {ref[3]:.3f} / {ref[5]:.3f} |")
    cols = np.array(means, dtype=float).T
    # a mean over all ten submodels, or none
    acc, tnr, near, rej = (float(c.mean()) if np.isfinite(c).all() else None for c in cols)
    lines.append(f"| mean | | | {_cell(acc)} | | {_cell(tnr)} | {_cell(near, 3)} | "
                 f"{_cell(rej)} | | | "
                 f"0.990 / 0.995 |")
    return "\n".join(lines)


def gamma_margins_table(boundary, margins: list[float]) -> str:
    """Markdown: for each validity margin m on Gamma, on the uniform held-out sets, the
    collided records passed as valid (Gamma > m) and the free ones rejected."""
    testsets = testsets_folder(boundary)
    lines = ["Validity margins on Gamma, uniform held-out sets: collided records passed as "
             "valid (Gamma > m) / free records rejected (Gamma <= m)", "",
             "| SM | " + " | ".join(f"m = {m:g}" for m in margins) + " |",
             "|" + "---|" * (len(margins) + 1)]
    passed, collided = np.zeros(len(margins)), 0
    for sm in SUBMODELS:
        r = gamma_margin_rates(boundary, sm.number, os.path.join(
            testsets, f"sm{sm.number:02d}-uniform.npz"), margins, boundary.margins[sm.number])
        passed += [x["false_free"] * r["collided"] for x in r["rates"]]
        collided += r["collided"]
        lines.append(f"| {sm.number} | " + " | ".join(
            f"{100 * x['false_free']:.1f} % / {100 * x['rejected_free']:.1f} %"
            for x in r["rates"]) + " |")
    lines.append("| all collided | " + " | ".join(f"{100 * v / collided:.1f} %"
                                                  for v in passed) + " |")
    return "\n".join(lines)
