"""The shipped models and held-out test sets: loadable, consistent, re-verifiable."""

import json
import os

import numpy as np
import pytest

from sca_gym import SUBMODELS, Boundary
from sca_gym.boundary import models_folder
from sca_gym.dataset import load_dataset
from sca_gym.learning import evaluate_boundary, evaluate_model, load_model

MARGINS = {"1cm": 0.01, "3cm": 0.03}


def _testset(kind: str, k: int) -> str:
    root = os.path.dirname(models_folder("icub_v2_5", "1cm"))
    return os.path.join(root, "testsets", f"sm{k:02d}-{kind}.npz")


@pytest.mark.parametrize("margin", sorted(MARGINS))
def test_shipped_boundary_loads_for_this_robot(margin, robot):
    boundary = Boundary.load("icub_v2_5", margin, robot)
    assert boundary.joint_names == robot.joint_names
    assert boundary.margin == MARGINS[margin]
    for sm in SUBMODELS:  # own network, or (not trained yet) the mirror partner's
        own = sm.number in boundary.cards
        assert boundary.sources[sm.number] == (sm.number if own else sm.mirror_of)
    assert all(boundary.sources[k] == k for k in (1, 2, 3, 4, 8, 9))
    g, d = boundary.gamma_and_grad(robot.sample(4, 0))
    assert g.shape == (4, 10) and d.shape == (4, 10, 29) and np.isfinite(d).all()


@pytest.mark.parametrize("k", [sm.number for sm in SUBMODELS])
def test_card_metrics_are_reproduced_from_the_committed_test_sets(k, robot):
    for margin in MARGINS:
        folder = models_folder("icub_v2_5", margin)
        if not os.path.exists(os.path.join(folder, f"sm{k:02d}.json")):
            boundary = Boundary.load("icub_v2_5", margin, robot)
            if boundary.margins[k] != MARGINS[margin]:  # a documented fallback (set.json)
                assert margin == "3cm" and boundary.margins[k] == 0.01 and boundary.notes
                continue
            # mirrored through the partner's network: still scored on its own test set
            assert evaluate_boundary(boundary, k, _testset("balanced", k))["accuracy"] > 0.5
            continue
        model = load_model(folder, k, robot)
        assert model.card["robot"]["hash"] == robot.model_hash
        assert model.card["training"]["command"].startswith("sca-gym train")
        for kind in ("balanced", "uniform"):
            recorded = model.card["metrics"][kind]
            fresh = evaluate_model(model, _testset(kind, k))
            assert fresh["content_hash"] == recorded["content_hash"]
            for key in ("samples", "accuracy", "TN", "TP", "FN", "FP"):
                assert fresh[key] == pytest.approx(recorded[key], abs=1e-12), (kind, key)
        # the fused whole-body evaluator scores exactly like the submodel's own network
        fused = evaluate_boundary(Boundary.load("icub_v2_5", margin, robot), k,
                                  _testset("balanced", k))
        assert fused["accuracy"] == pytest.approx(model.card["metrics"]["balanced"][
            "accuracy"], abs=2e-5)


def test_committed_test_sets_are_balanced_and_uniform_as_documented():
    for sm in SUBMODELS:
        balanced = load_dataset(_testset("balanced", sm.number))
        uniform = load_dataset(_testset("uniform", sm.number))
        assert len(balanced) >= 50000 and len(uniform) >= 20000
        assert np.mean(balanced.label == 0) == pytest.approx(0.5, abs=0.01)
        assert (uniform.source == 0).all() and uniform.config.uniform
        assert balanced.config.seed != uniform.config.seed


def test_gamma_margins_trade_false_free_for_rejected_free(robot, capsys):
    """A validity margin m on Gamma passes fewer collided postures as m grows and
    rejects more free ones; at m = 0 it is the card's false-free rate."""
    from sca_gym.cli import main
    from sca_gym.learning import gamma_margin_rates

    boundary = Boundary.load("icub_v2_5", "1cm", robot)
    r = gamma_margin_rates(boundary, 2, _testset("uniform", 2), [0.0, 1.0, 2.0])
    passed = [x["false_free"] for x in r["rates"]]
    rejected = [x["rejected_free"] for x in r["rates"]]
    assert passed[0] > passed[1] > passed[2] and rejected[0] < rejected[1] < rejected[2]
    card = boundary.cards[2]["metrics"]["uniform"]
    assert passed[0] == pytest.approx(card["false_free_rate"], abs=1e-9)
    assert main(["models", "--gamma-margins", "0", "2"]) == 0
    assert "| all collided |" in capsys.readouterr().out


def test_a_copy_of_a_model_set_is_judged_on_the_shipped_held_out_sets(tmp_path, capsys):
    # `sca-gym models --models FOLDER` for a set with no testsets folder beside it (a
    # calibrated copy under results/, say): the mirrored rows and the collided sets'
    # false-free rates come from the shipped held-out sets, as for the shipped set
    import shutil

    from sca_gym.cli import main

    shutil.copytree(models_folder("icub_v2_5", "1cm"), tmp_path / "nn-1cm")
    tables = []
    for models in ("icub_v2_5", str(tmp_path / "nn-1cm")):
        assert main(["models", "--models", models]) == 0
        tables.append(capsys.readouterr().out.split("\n", 1)[1])
    assert tables[0] == tables[1]
    assert "| 5 | mirror of 3 | - | 0." in tables[1]


def test_model_agreement_is_the_cards_false_free_rate_for_an_exact_model(robot):
    # The cross-geometry measure, on a model of the exact meshes, is its own metrics:
    # the meshes' collided postures it calls free are 1 - TNR of its card.
    from sca_gym.learning.model import load_model
    from sca_gym.learning.study import model_agreement

    model = load_model(models_folder("icub_v2_5", "1cm"), 2, robot)
    agreement = model_agreement(model)
    for kind in ("balanced", "uniform", "rejection"):
        card = model.card["metrics"][kind]
        assert agreement[kind]["collided_called_free"] == pytest.approx(1 - card["TNR"])
        assert agreement[kind]["free_called_collided"] == pytest.approx(1 - card["TPR"])


def test_a_model_sets_agreement_serves_its_mirrored_submodels(robot):
    # Through the set (float32 fused kernel) submodel 2 is called as its own network
    # calls it, and mirrored submodel 6 (through 2's mirror network) is scored too.
    from sca_gym.learning.study import boundary_agreement, model_agreement

    boundary = Boundary.load(robot=robot)
    own = model_agreement(load_model(models_folder("icub_v2_5", "1cm"), 2, robot))
    via_set = boundary_agreement(boundary, 2)
    for kind, r in own.items():
        assert via_set[kind]["collided_called_free"] == pytest.approx(
            r["collided_called_free"], abs=1e-3)
    mirrored = boundary_agreement(boundary, 6)
    assert set(mirrored) >= {"balanced", "uniform"}
    assert 0 <= mirrored["uniform"]["collided_called_free"] < 0.2


def test_agreement_of_a_set_from_the_cli_writes_its_json_into_a_new_folder(tmp_path):
    from sca_gym.cli import main
    from sca_gym.learning.study import boundary_agreement

    out = tmp_path / "new" / "folder"
    folder = models_folder("icub_v2_5", "paper")
    assert main(["study", "--agreement", "paper", "--model-dir", folder, "--submodel", "9",
                 "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "agreement-paper-models.json").read_text())
    assert report["geometry"] == "paper" and report["models"] == folder
    expected = boundary_agreement(Boundary.load(folder), 9)
    assert report["submodels"]["9"] == json.loads(json.dumps(expected))


def test_the_paper_protocol_set_learned_its_own_geometry(robot):
    # nn-paper: the authors' palm boxes and 1 mm, judged on its own rejection-sampled
    # sets (testsets-paper); refused against a checker of the exact meshes
    from sca_gym.mesh_checker import MeshChecker

    folder = models_folder("icub_v2_5", "paper")
    boundary = Boundary.load("icub_v2_5", "paper", robot)
    assert boundary.geometry == "paper" and boundary.margin == 0.001
    assert boundary.sources[5] == 3 and boundary.sources[6] == 2  # mirrored, as in the paper
    with pytest.raises(ValueError, match="paper"):
        boundary.check_truth(MeshChecker(robot))
    tests = os.path.join(os.path.dirname(folder), "testsets-paper")
    for k in (1, 4, 9):
        model = load_model(folder, k, robot)
        recorded = model.card["metrics"]["rejection"]
        assert (recorded["geometry"], recorded["sampling"]) == ("paper", "rejection")
        fresh = evaluate_model(model, os.path.join(tests, f"sm{k:02d}-rejection.npz"))
        assert fresh["content_hash"] == recorded["content_hash"]
        assert fresh["accuracy"] == pytest.approx(recorded["accuracy"], abs=1e-12)
