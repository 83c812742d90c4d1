"""Gamma's zero moved to a false-free rate on uniform collided calibration sets."""

import json

import numpy as np
import pytest

from sca_gym.cli import main
from sca_gym.dataset import load_dataset
from sca_gym.dataset.sampler import submodel_postures
from sca_gym.learning import load_model, model_files
from sca_gym.learning.false_free import (
    RECORD,
    false_free_offset,
    partner_gamma,
    restore,
    served,
)
from sca_gym.learning.model import weights_hash
from sca_gym.submodels import submodel


def test_the_offset_is_the_smallest_that_calls_at_most_the_rate_free():
    g = np.array([-1.0, 0.2, 0.5, 3.0])
    assert false_free_offset(g, 0.25) == 0.5  # only 3.0 left above: 1 of 4
    assert np.mean(g > false_free_offset(g, 0.5)) <= 0.5
    assert false_free_offset(g, 0.0) == 3.0
    assert false_free_offset(np.array([-2.0, -1.0]), 0.02) == 0.0  # already: not moved
    with pytest.raises(ValueError, match=r"in \[0, 1\)"):
        false_free_offset(g, 1.0)


def test_a_network_serves_its_own_submodel_and_its_mirror():
    assert served(3, [5, 6]) == [3, 5]
    assert served(2, [5, 6]) == [2, 6]
    assert served(1, [5, 6]) == [1]


def test_a_partners_gamma_through_the_mirror_map_is_the_boundarys():
    # 5 (right arm vs left leg) goes through 3's network, as Boundary.load evaluates it
    from sca_gym import Boundary

    boundary = Boundary.load(margin="1cm", dtype=np.float64)
    model = load_model(boundary.folder, 3, boundary.robot)
    x = np.random.default_rng(0).random((64, submodel(5).dim))
    q = submodel_postures(boundary.robot, submodel(5), x)
    np.testing.assert_allclose(partner_gamma(model, 5, x), boundary.gamma(q)[:, 4],
                               rtol=1e-6, atol=1e-5)
    with pytest.raises(ValueError, match="does not serve submodel 6"):
        partner_gamma(model, 6, np.zeros((1, submodel(6).dim)))


RECIPE = {"train": {"size": 300, "seed": 0, "chunk_size": 100},
          "tests": {"collided": {"size": 50, "seed": 1100, "chunk_size": 50,
                                 "balance": "none", "ratios": [1, 0, 0], "budget": 500}},
          "calibration": {"size": 200, "seed": 1200, "chunk_size": 100, "balance": "none",
                          "ratios": [1, 0, 0], "budget": 500},
          "sets": {"nn-1cm": {"margin": 0.01, "submodels": [9], "mirrored": [10],
                              "hidden": [8, 4], "max_epochs": 3, "max_minutes": 2}}}


def _run(tmp_path, recipe: dict, *argv: str) -> int:
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    return main([*argv, "--recipe", str(path), "--data-root", str(tmp_path / "data"),
                 "--workers", "1", "--quiet"])


def _raw_gammas(model, tmp_path) -> dict:
    """The trained network's Gamma on the collided records of 9's and 10's sets."""
    raw = load_model(*model)
    restore(raw)
    sets = {m: load_dataset(str(tmp_path / "data" / "calibration" / f"sm{m:02d}"))
            for m in (9, 10)}
    return {m: partner_gamma(raw, m, d.features[d.collided(0.01)]) for m, d in sets.items()}


def test_a_recipe_moves_the_zero_on_every_submodel_its_network_serves(tmp_path):
    # false_free_of: 9's network serves 9 and (mirrored) 10; its offset is the larger of
    # the two order statistics on the calibration sets, folded into the weights, the
    # held-out metrics rescored. Run again it changes nothing; another rate starts from
    # the trained zero, so coming back gives the same weights bit for bit.
    recipe = json.loads(json.dumps(RECIPE))
    recipe["sets"]["nn-1cm"]["false_free_of"] = {"9": 0.05}
    out = tmp_path / "models"
    assert _run(tmp_path, recipe, "rebuild", "--out", str(out)) == 0
    folder = str(out / "nn-1cm")
    card = load_model(folder, 9).card
    record = card[RECORD]
    gammas = _raw_gammas((folder, 9), tmp_path)
    assert record["offset"] == max(false_free_offset(g, 0.05) for g in gammas.values())
    assert set(record["sets"]) == {"9", "10"}
    for m, s in record["sets"].items():
        assert s["false_free_after"] <= 0.05
        assert s["false_free_before"] == pytest.approx(np.mean(gammas[int(m)] > 0))
    assert record["command"].startswith("sca-gym calibrate --recipe")
    # the card's held-out metrics are those of the moved zero
    from sca_gym.learning import evaluate_model

    model = load_model(folder, 9)
    now = evaluate_model(model, card["metrics"]["collided"]["dataset"])
    assert card["metrics"]["collided"]["accuracy"] == now["accuracy"]
    calibrated = card["weights_sha256"]
    seconds = card["training"]["seconds"]
    assert _run(tmp_path, recipe, "rebuild", "--out", str(out)) == 0
    card = load_model(folder, 9).card
    assert (card["weights_sha256"], card["training"]["seconds"]) == (calibrated, seconds)
    recipe["sets"]["nn-1cm"]["false_free_of"] = {"9": 0.5}
    assert _run(tmp_path, recipe, "rebuild", "--out", str(out)) == 0
    card = load_model(folder, 9).card
    assert card[RECORD]["offset"] <= record["offset"]
    assert card[RECORD]["free_bias_before"] == record["free_bias_before"]
    recipe["sets"]["nn-1cm"]["false_free_of"] = {"9": 0.05}
    assert _run(tmp_path, recipe, "rebuild", "--out", str(out)) == 0
    assert load_model(folder, 9).card["weights_sha256"] == calibrated


def test_cli_calibrate_moves_a_trained_sets_zero_into_another_folder(tmp_path, capsys):
    # sca-gym calibrate: a set rebuilt without false_free_of, then calibrated into
    # --out; the source set is left as it was.
    out = tmp_path / "models"
    assert _run(tmp_path, RECIPE, "rebuild", "--out", str(out)) == 0
    source = str(out / "nn-1cm")
    npz = model_files(source, 9)[0]
    before = weights_hash(dict(np.load(npz)))
    assert _run(tmp_path, RECIPE, "calibrate", "--set", "nn-1cm", "--model-dir",
                source, "--out", str(tmp_path / "calibrated")) == 2
    assert "moves no network's zero" in capsys.readouterr().err
    recipe = json.loads(json.dumps(RECIPE))
    recipe["sets"]["nn-1cm"]["false_free_of"] = {"9": 0.05}
    assert _run(tmp_path, recipe, "calibrate", "--set", "nn-1cm", "--model-dir", source,
                "--out", str(tmp_path / "calibrated")) == 0
    assert "submodel 9: offset" in capsys.readouterr().out
    moved = load_model(str(tmp_path / "calibrated"), 9).card
    assert max(s["false_free_after"] for s in moved[RECORD]["sets"].values()) <= 0.05
    assert (tmp_path / "calibrated" / "set.json").exists()
    assert weights_hash(dict(np.load(npz))) == before
    assert RECORD not in load_model(source, 9).card
    # a set of postures collided below 1 cm cannot calibrate a 3 cm network
    from sca_gym.learning.false_free import calibrate

    model = load_model(source, 9)
    model.card["thresholds_m"]["collided"] = 0.03
    path = str(tmp_path / "data" / "calibration" / "sm09")
    with pytest.raises(ValueError, match="cannot calibrate a network of the 0.03 m"):
        calibrate(model, 0.05, {9: (path, load_dataset(path))})
    del recipe["calibration"]
    assert _run(tmp_path, recipe, "calibrate", "--set", "nn-1cm", "--model-dir", source,
                "--out", str(tmp_path / "calibrated")) == 2
    assert 'no "calibration" datasets' in capsys.readouterr().err


def test_the_shipped_1cm_set_calls_at_most_2_percent_of_uniform_collided_postures_free():
    # The false-free target on the committed collided held-out sets (5000 uniform
    # collided postures per submodel), through Boundary.load() as users get it; the arm
    # networks carry the recipe's calibration, which no held-out set took part in.
    import os

    from sca_gym import Boundary
    from sca_gym.learning.evaluate import evaluate_boundary
    from sca_gym.learning.recipe import Recipe

    boundary = Boundary.load()
    root = os.path.dirname(boundary.folder)
    for k, rate in Recipe.read(os.path.join(root, "recipe.json")).false_free("nn-1cm").items():
        assert boundary.cards[k][RECORD]["false_free"] == rate
    for k in range(1, 11):
        path = os.path.join(root, "testsets", f"sm{k:02d}-collided.npz")
        assert evaluate_boundary(boundary, k, path)["false_free_rate"] <= 0.02, k
