"""Learning Gamma (paper Section IV-C): the network, metrics, training, model cards."""

import json
import os
import shutil

import numpy as np
import pytest

from sca_gym.cli import main
from sca_gym.dataset import DatasetConfig, generate_dataset, load_dataset, pack_dataset
from sca_gym.learning import (
    Network,
    TrainConfig,
    confusion,
    evaluate_model,
    load_model,
    model_files,
    train_model,
    train_network,
)
from sca_gym.learning.calibration import tnr_offset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A tiny dataset of submodel 4 (left arm vs torso): 900 train, 300 test records."""
    root = tmp_path_factory.mktemp("data")
    generate_dataset(DatasetConfig(submodel=4, size=900, chunk_size=300, seed=0),
                     str(root / "train"), log=lambda m: None)
    generate_dataset(DatasetConfig(submodel=4, size=300, chunk_size=300, seed=1),
                     str(root / "test"), log=lambda m: None)
    return str(root / "train"), str(root / "test")


@pytest.fixture(scope="module")
def model(data, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("models"))
    m = train_model(data[0], out, config=TrainConfig(seed=0, max_epochs=150, patience=150),
                    command="test")
    return m, out


def test_confusion_matches_a_hand_computed_matrix():
    collided = np.array([True, True, False, False, False])
    gamma = np.array([-1.0, 2.0, 3.0, -0.5, 1.0])  # > 0 means predicted free
    m = confusion(collided, gamma)
    # TN: collided called collided (1), FP: collided called free (1),
    # TP: free called free (2), FN: free called collided (1); shares of 5
    assert (m["TN"], m["FP"], m["TP"], m["FN"]) == (0.2, 0.2, 0.4, 0.2)
    assert m["accuracy"] == pytest.approx(0.6)
    assert m["TNR"] == pytest.approx(0.5) and m["TPR"] == pytest.approx(2 / 3)
    assert m["false_free_rate"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="equal-length"):
        confusion(collided, gamma[:3])


def test_gamma_gradient_is_eq5():
    rng = np.random.default_rng(0)
    widths = (9, 50, 30, 10, 2)
    pairs = list(zip(widths, widths[1:], strict=False))
    net = Network([rng.normal(size=(o, i)) / np.sqrt(i) for i, o in pairs],
                  [rng.normal(size=o) for o in widths[1:]])
    x = rng.random((5, 9))
    gamma, grad = net.gamma_and_grad(x)
    np.testing.assert_allclose(gamma, net.logits(x)[:, 1] - net.logits(x)[:, 0])
    eps = 1e-6
    numeric = np.stack([(net.gamma(x + eps * e) - net.gamma(x - eps * e)) / (2 * eps)
                        for e in np.eye(9)], axis=1)
    np.testing.assert_allclose(grad, numeric, atol=1e-7)
    assert net.n_parameters == 9 * 50 + 50 + 50 * 30 + 30 + 30 * 10 + 10 + 10 * 2 + 2


def test_tiny_network_learns_well_above_chance(model, data):
    m, _ = model
    test = evaluate_model(m, data[1])
    assert test["samples"] == 300
    assert test["accuracy"] > 0.8, test
    assert m.card["training"]["train_accuracy"] > 0.8
    assert m.card["n_parameters"] == 10 * 50 + 50 + 1500 + 30 + 300 + 10 + 22


def test_saved_model_reloads_identically_and_is_deterministic(model, data, robot):
    m, out = model
    again = load_model(out, 4, robot)
    x = np.random.default_rng(1).random((50, 10))
    np.testing.assert_array_equal(again.gamma(x), m.gamma(x))
    twin = train_model(data[0], config=TrainConfig(seed=0, max_epochs=5, patience=5))
    twin2 = train_model(data[0], config=TrainConfig(seed=0, max_epochs=5, patience=5))
    np.testing.assert_array_equal(twin.gamma(x), twin2.gamma(x))


@pytest.mark.parametrize("field, value, message", [
    (("robot", "model"), "iCubGenova04", "trained for the robot model 'iCubGenova04'"),
    (("robot", "hash"), "0" * 64, "other URDF/mesh files"),
    (("robot", "joint_order"), "swap", "another joint order"),
    (("features",), ["torso_roll"], "not those of submodel 4"),
])
def test_a_card_for_another_robot_is_refused(model, robot, tmp_path, field, value, message):
    m, out = model
    card = json.loads(json.dumps(m.card))
    target = card
    for key in field[:-1]:
        target = target[key]
    if value == "swap":
        order = list(target[field[-1]])
        order[0], order[1] = order[1], order[0]
        value = order
    target[field[-1]] = value
    m.save(str(tmp_path))
    with open(model_files(str(tmp_path), 4)[1], "w") as fh:
        json.dump(card, fh)
    with pytest.raises(ValueError, match=message):
        load_model(str(tmp_path), 4, robot)


def test_cli_train_and_evaluate_record_metrics(data, tmp_path, capsys):
    out = str(tmp_path / "nn")
    assert main(["train", "--submodel", "4", "--data", data[0], "--out", out,
                 "--max-epochs", "3", "--quiet"]) == 0
    assert main(["evaluate", "--model-dir", out, "--submodel", "4", "--data", data[1],
                 "--record", "balanced"]) == 0
    card = json.load(open(model_files(out, 4)[1]))
    metrics = card["metrics"]["balanced"]
    assert metrics["samples"] == 300
    # the buckets partition the records: their shares called right average to accuracy
    test = load_dataset(data[1])
    counts = {"collided": np.sum(test.distance < 0.01),
              "near": np.sum((test.distance >= 0.01) & (test.distance < 0.05)),
              "free": np.sum(test.distance >= 0.05)}
    assert sum(counts[k] * (metrics["by_bucket"][k] or 0) for k in counts) / 300 == (
        pytest.approx(metrics["accuracy"]))
    assert card["training"]["command"].startswith("sca-gym ")
    assert card["dataset"]["records"] == 900
    assert main(["train", "--submodel", "5", "--data", data[0], "--out", out]) == 2
    assert "holds a dataset of submodel 4" in capsys.readouterr().err


def test_an_interrupted_training_resumes_to_the_weights_of_an_uninterrupted_one(data, tmp_path):
    """A run stopped after epoch 12 and resumed to epoch 24 ends with the weights, best
    epoch and history of one run of 24 epochs; a checkpoint of other data or options
    is refused, a damaged one gets a message."""

    d = load_dataset(data[0])
    y = d.distance < 0.01
    config = TrainConfig(seed=3, hidden=(8, 8, 4), max_epochs=24, patience=100)
    whole, info = train_network(d.features, y, config)
    ckpt = str(tmp_path / "sm04.checkpoint.pt")
    shorter = TrainConfig(seed=3, hidden=(8, 8, 4), max_epochs=12, patience=100)
    train_network(d.features, y, shorter, checkpoint=ckpt, log=lambda m: None)
    said = []
    resumed, again = train_network(d.features, y, config, checkpoint=ckpt, log=said.append)
    assert said and "after epoch 12" in said[0]
    assert all(np.array_equal(a, b) for a, b in zip(whole.weights, resumed.weights, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(whole.biases, resumed.biases, strict=True))
    assert again["history"] == info["history"] and again["best_epoch"] == info["best_epoch"]
    assert again["resumed_after_epochs"] == [12] and "resumed_after_epochs" not in info
    with pytest.raises(ValueError, match="another training .*data differ"):
        train_network(d.features, ~y, config, checkpoint=ckpt)
    with pytest.raises(ValueError, match="option lr differ"):
        train_network(d.features, y, TrainConfig(seed=3, hidden=(8, 8, 4), lr=1e-3),
                      checkpoint=ckpt)
    with open(ckpt, "r+b") as fh:
        fh.truncate(100)
    with pytest.raises(ValueError, match="cannot be read.*--fresh"):
        train_network(d.features, y, config, checkpoint=ckpt)


def test_cli_train_keeps_no_checkpoint_once_saved_and_refuses_another_runs(data, tmp_path,
                                                                          capsys):
    from sca_gym.learning.checkpoint import checkpoint_path

    out = str(tmp_path / "nn")
    args = ["train", "--submodel", "4", "--data", data[0], "--out", out, "--max-epochs", "3",
            "--quiet", "--checkpoint-minutes", "0"]
    assert main(args) == 0
    ckpt = checkpoint_path(out, 4)
    assert os.path.exists(model_files(out, 4)[0]) and not os.path.exists(ckpt)
    # an interrupted run of other options left its checkpoint: refused, then --fresh

    d = load_dataset(data[0])
    train_network(d.features, d.distance < 0.01, TrainConfig(seed=1, max_epochs=2),
                  checkpoint=ckpt)
    assert main(args) == 2
    assert "option seed differ" in capsys.readouterr().err and os.path.exists(ckpt)
    assert main([*args, "--fresh"]) == 0 and not os.path.exists(ckpt)


def test_restarts_keep_the_initialisation_of_best_validation_accuracy(data, tmp_path):
    """restarts = 3 trains from seeds 3, 1003, 2003 on the validation rows of seed 3 and
    keeps the best by validation accuracy; its first initialisation is the plain run's
    (so does the record of its options), and the CLI leaves no checkpoint of any."""
    d = load_dataset(data[0])
    y = d.distance < 0.01
    plain = TrainConfig(seed=3, hidden=(8, 4), max_epochs=40)
    assert "restarts" not in plain.to_dict()  # the records of earlier runs compare
    one, one_info = train_network(d.features, y, plain)
    net, info = train_network(d.features, y, TrainConfig(seed=3, hidden=(8, 4), max_epochs=40,
                                                         restarts=3))
    runs = info["restarts"]
    assert [r["init_seed"] for r in runs] == [3, 1003, 2003]
    assert runs[0]["val_accuracy"] == one_info["val_accuracy"]
    assert len({r["val_accuracy"] for r in runs}) > 1  # other initialisations, other runs
    best = max(r["val_accuracy"] for r in runs)
    assert info["val_accuracy"] == best == runs[info["kept_restart"]]["val_accuracy"]
    val = np.random.default_rng(3).permutation(len(y))[:info["val_samples"]]
    assert np.mean((net.gamma(d.features[val]) <= 0) == y[val]) == pytest.approx(best,
                                                                                 abs=1e-6)
    if info["kept_restart"] == 0:
        assert all(np.array_equal(a, b) for a, b in zip(net.weights, one.weights, strict=True))
    out = str(tmp_path / "nn")
    assert main(["train", "--submodel", "4", "--data", data[0], "--out", out, "--max-epochs",
                 "2", "--restarts", "2", "--quiet", "--checkpoint-minutes", "0"]) == 0
    card = json.load(open(model_files(out, 4)[1]))
    assert card["training"]["config"]["restarts"] == 2 and len(card["training"]["restarts"]) == 2
    assert not [f for f in os.listdir(out) if "checkpoint" in f]
    with pytest.raises(ValueError, match="restarts must be at least 1"):
        train_network(d.features, y, TrainConfig(restarts=0))


def test_a_tnr_calibration_moves_gammas_zero_by_the_validation_rows_alone(data, tmp_path):
    """tnr = 0.99: Gamma' = Gamma - b, b the smallest offset >= 0 at which 99 % of the
    validation rows' collided records have Gamma <= b; the weights are the plain run's."""
    d = load_dataset(data[0])
    y, x = d.distance < 0.01, d.features
    plain_config = TrainConfig(seed=3, hidden=(8, 4), max_epochs=40)
    assert "tnr" not in plain_config.to_dict()  # the records of earlier runs compare
    plain, _ = train_network(x, y, plain_config)
    net, info = train_network(x, y, TrainConfig(seed=3, hidden=(8, 4), max_epochs=40,
                                                tnr=0.99))
    val = np.random.default_rng(3).permutation(len(y))[:info["val_samples"]]
    before = plain.gamma(x[val])[y[val]]
    b = info["calibration"]["offset"]
    assert b == tnr_offset(before, 0.99) > 0  # (this small network is short of it)
    assert np.mean(before <= b) >= 0.99 > np.mean(before < b)  # the smallest such offset
    assert np.allclose(net.gamma(x), plain.gamma(x) - b, rtol=0, atol=1e-9)
    assert all(np.array_equal(u, v) for u, v in zip(net.weights, plain.weights, strict=True))
    after = float(np.mean(net.gamma(x[val])[y[val]] <= 0))
    assert after >= 0.99 and info["calibration"]["after"]["TNR"] == pytest.approx(after)
    assert tnr_offset(np.array([-2.0, -1.0, 0.5, 3.0]), 0.75) == 0.5
    assert tnr_offset(np.array([-2.0, -1.0]), 0.99) == 0.0  # already: not moved
    with pytest.raises(ValueError, match="in \\(0, 1\\]"):
        tnr_offset(before, 1.5)
    out = str(tmp_path / "nn")
    assert main(["train", "--submodel", "4", "--data", data[0], "--out", out, "--max-epochs",
                 "2", "--tnr", "0.99", "--quiet"]) == 0
    card = json.load(open(model_files(out, 4)[1]))
    assert card["training"]["config"]["tnr"] == 0.99
    assert card["training"]["calibration"]["after"]["TNR"] >= 0.99


@pytest.mark.parametrize("method", ["svm", "sparse-svm"])
def test_kernel_baselines_train_save_and_follow_eq2(method, data, tmp_path, robot):
    hyper = {"C": 100.0, "gamma": 1.0}
    m = train_model(data[0], str(tmp_path), method=method, kernel_size=600, hyper=hyper)
    assert m.card["method"] == method and m.card["training"]["train_samples"] == 600
    assert evaluate_model(m, data[1])["accuracy"] > 0.75
    again = load_model(str(tmp_path), 4, robot)
    x = np.random.default_rng(2).random((6, 10))
    np.testing.assert_array_equal(again.gamma(x), m.gamma(x))
    g, grad = again.network.gamma_and_grad(x)
    np.testing.assert_allclose(g, m.gamma(x))
    eps = 1e-6
    numeric = np.stack([(m.gamma(x + eps * e) - m.gamma(x - eps * e)) / (2 * eps)
                        for e in np.eye(10)], axis=1)
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7)


def test_report_runs_the_protocol_and_writes_tables(tmp_path):
    root = tmp_path / "data"
    generate_dataset(DatasetConfig(submodel=9, size=500, chunk_size=250),
                     str(root / "sm09"), log=lambda m: None)
    out = str(tmp_path / "results")
    assert main(["report", "--data-root", str(root), "--out", out, "--methods", "nn", "svm",
                 "--repetitions", "2", "--test-size", "150", "--kernel-size", "200",
                 "--submodels", "9", "--max-epochs", "5"]) == 0
    report = json.load(open(f"{out}/report.json"))
    nn = report["submodels"]["9"]["nn"]
    assert len(nn["runs"]) == 2 and nn["runs"][0]["samples"] == 150
    svm = report["submodels"]["9"]["svm"]
    assert svm["mean"]["train_samples"] == 200
    tables = open(f"{out}/tables.md").read()
    assert "Table VI" in tables and "Table IV" in tables and "| 9 | 9 |" in tables
    assert "/ 0.998" in tables  # the paper's test accuracy for submodels 9 and 10

    # An interrupted report resumes: finished repetitions are kept, missing ones redone.
    args = ["report", "--data-root", str(root), "--out", out, "--methods", "nn",
            "--repetitions", "2", "--test-size", "150", "--kernel-size", "200",
            "--submodels", "9", "--max-epochs", "5"]
    runs = list(nn["runs"])
    nn["runs"] = runs[:1]
    with open(f"{out}/report.json", "w") as fh:
        json.dump(report, fh)
    assert main(args) == 0
    resumed = json.load(open(f"{out}/report.json"))["submodels"]["9"]["nn"]["runs"]
    assert resumed[0] == runs[0] and len(resumed) == 2
    assert resumed[1]["accuracy"] == runs[1]["accuracy"]  # same seed, same split
    assert main(args[:-1] + ["6"]) == 2  # other settings are refused, not mixed in

    # Runs split by method (one per core) merge into one report with every table.
    report = json.load(open(f"{out}/report.json"))
    parts = []
    for method, drop in (("nn", "svm"), ("svm", "nn")):
        entry = {kk: v for kk, v in report["submodels"]["9"].items() if kk != drop}
        part = {**report, "submodels": {"9": entry}}
        parts.append(str(tmp_path / f"{method}.json"))
        json.dump(part, open(parts[-1], "w"))
    merged_dir = str(tmp_path / "merged")
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 0
    merged = json.load(open(f"{merged_dir}/report.json"))
    assert merged["submodels"]["9"]["svm"] == report["submodels"]["9"]["svm"]
    assert merged["submodels"]["9"]["nn"] == report["submodels"]["9"]["nn"]
    tables = open(f"{merged_dir}/tables.md").read()
    assert "Table VI" in tables and "Table IV" in tables and "Table II" in tables
    other = {**json.load(open(parts[0])), "test_size": 99}
    json.dump(other, open(parts[0], "w"))
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 2  # not comparable


def test_report_of_a_recipe_set_trains_its_own_networks(tmp_path, capsys):
    # Table VI of a model set: each split trains the set's network (here submodel 8 on
    # joints and three point distances, scaled on the split's training rows), exactly
    # as a network trained by hand on that split.
    from sca_gym.learning.points_network import PointsNetwork
    from sca_gym.link_points import PointDistances
    from sca_gym.robot import ICub

    pairs = ["l_foot:0|r_foot:0", "l_ankle_1|r_ankle_1", "l_upper_leg|r_foot:7"]
    recipe = {"train": {"size": 400, "seed": 0, "chunk_size": 200},
              "tests": {"uniform": {"size": 300, "seed": 5, "uniform": True}},
              "sets": {"nn-1cm": {"margin": 0.01, "submodels": [8],
                                               "hidden": [8, 4],
                                               "method_of": {"8": "nn-points"},
                                               "point_pairs_of": {"8": pairs},
                                               "restarts_of": {"8": 2}}}}
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    root = tmp_path / "data"
    generate_dataset(DatasetConfig(submodel=8, size=400, chunk_size=200),
                     str(root / "train" / "sm08"), log=lambda m: None)
    out = str(tmp_path / "report")
    argv = ["report", "--recipe", str(path), "--set", "nn-1cm", "--data-root", str(root),
            "--out", out, "--repetitions", "2", "--test-size", "100", "--max-epochs", "3"]
    assert main(argv) == 2  # its held-out sets are not made yet
    held = tmp_path / "testsets" / "sm08-uniform.npz"
    held.parent.mkdir()
    generate_dataset(DatasetConfig(submodel=8, size=300, seed=5, ratios=None),
                     str(root / "uniform"), log=lambda m: None)
    pack_dataset(load_dataset(str(root / "uniform")), str(held))
    assert main(argv) == 0
    report = json.load(open(f"{out}/report.json"))
    assert report["networks"]["8"]["point_pairs"] == pairs and report["margin"] == 0.01
    assert report["networks"]["8"]["restarts"] == 2 and "restarts" not in report["train_config"]
    run = report["submodels"]["8"]["nn"]["runs"][1]

    data = load_dataset(str(root / "train" / "sm08"))
    perm = np.random.default_rng(1).permutation(400)
    train, test = perm[100:], perm[:100]
    robot = ICub()
    named = PointDistances.named(robot, 8, pairs)
    net, inputs = PointsNetwork.scaled_with_inputs(None, 8, named.pairs, data.features[train],
                                                   robot, named.segment_pairs)
    y = data.collided(0.01)
    net.network, _ = train_network(inputs, y[train], TrainConfig(seed=1, hidden=(8, 4),
                                                                 max_epochs=3, restarts=2))
    gamma = net.gamma(data.features[test])
    assert run["accuracy"] == pytest.approx(np.mean((gamma <= 0) == y[test]), abs=1e-12)
    uniform = load_dataset(str(held))
    agree = (net.gamma(uniform.features) <= 0) == uniform.collided(0.01)
    assert run["uniform_accuracy"] == pytest.approx(np.mean(agree), abs=1e-12)
    assert "held-out sets" in open(f"{out}/tables.md").read()
    assert run["n_parameters"] == (12 + 3) * 8 + 8 + 8 * 4 + 4 + 4 * 2 + 2 + 2 * 3
    # A later run of another submodel, under a recipe whose network of 8 has changed
    # since, merges with this one, each row under its own network; 8 under two does not.
    changed = {**report["networks"]["8"], "point_pairs": pairs[:2]}
    later = {**report, "networks": {"8": changed, "9": {"method": "nn", "hidden": [4]}},
             "submodels": {"9": report["submodels"]["8"]}}
    parts = [f"{out}/report.json", str(tmp_path / "later.json")]
    json.dump(later, open(parts[1], "w"))
    merged_dir = str(tmp_path / "merged")
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 0
    merged = json.load(open(f"{merged_dir}/report.json"))
    assert merged["networks"] == {"8": report["networks"]["8"], "9": {"method": "nn",
                                                                      "hidden": [4]}}
    json.dump({**later, "submodels": {"8": report["submodels"]["8"]}}, open(parts[1], "w"))
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 2
    assert "another network" in capsys.readouterr().err
    # --replace: a later file's row of 8 (a re-run network) supersedes the earlier one
    assert main(["report", "--merge", *parts, "--out", merged_dir, "--replace"]) == 0
    merged = json.load(open(f"{merged_dir}/report.json"))
    assert merged["networks"]["8"] == changed and merged["train_config"] == report["train_config"]
    # Runs under another training cap merge, each submodel's cap recorded with its rows;
    # one submodel's runs under two caps do not.
    cap = report["train_config"]["max_minutes"]
    capped = {**later, "train_config": {**report["train_config"], "max_minutes": cap / 10},
              "submodels": {"9": report["submodels"]["8"]}}
    json.dump(capped, open(parts[1], "w"))
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 0
    merged = json.load(open(f"{merged_dir}/report.json"))
    assert "max_minutes" not in merged["train_config"]
    assert [merged["submodels"][k]["max_minutes"] for k in ("8", "9")] == [cap, cap / 10]
    assert f"(minutes): 8: {cap:g}, 9: {cap / 10:g}." in open(f"{merged_dir}/tables.md").read()
    # Such a merged report merges again, each submodel under the cap it recorded: 9
    # re-run under the first cap makes it one cap again.
    again, rerun = str(tmp_path / "again"), str(tmp_path / "rerun.json")
    json.dump({**later, "submodels": {"9": report["submodels"]["8"]}}, open(rerun, "w"))
    assert main(["report", "--merge", f"{merged_dir}/report.json", parts[0], "--out", again,
                 "--replace"]) == 0
    merged = json.load(open(f"{again}/report.json"))
    assert [merged["submodels"][k]["max_minutes"] for k in ("8", "9")] == [cap, cap / 10]
    assert main(["report", "--merge", f"{merged_dir}/report.json", rerun, "--out", again,
                 "--replace"]) == 0
    merged = json.load(open(f"{again}/report.json"))
    assert merged["train_config"]["max_minutes"] == cap
    assert not any("max_minutes" in e for e in merged["submodels"].values())
    json.dump({**capped, "submodels": {"8": report["submodels"]["8"]},
               "networks": report["networks"]}, open(parts[1], "w"))
    assert main(["report", "--merge", *parts, "--out", merged_dir]) == 2
    assert "another training cap" in capsys.readouterr().err

    recipe["sets"]["nn-1cm"]["point_pairs_of"]["8"] = pairs[:2]  # not mixed in
    path.write_text(json.dumps(recipe))
    assert main(argv) == 2
    assert main([*argv, "--methods", "svm"]) == 2  # a set's Table VI is of networks
    generate_dataset(DatasetConfig(submodel=8, size=100, seed=5, ratios=None,
                                   geometry="paper"), str(root / "paper"), log=lambda m: None)
    pack_dataset(load_dataset(str(root / "paper")), str(held))
    elsewhere = [str(tmp_path / "other") if a == out else a for a in argv]
    assert main(elsewhere) == 2  # a held-out set of another geometry
    assert "geometry 'paper'" in capsys.readouterr().err


def test_centring_is_folded_exactly_into_the_first_layer(data):
    """Training uses u = 2x - 1; the saved network must give the same predictions on x
    as the trained one did on u (its validation accuracy is reproduced)."""
    from sca_gym.dataset import load_dataset

    d = load_dataset(data[0])
    y = d.distance < 0.01
    config = TrainConfig(seed=3, max_epochs=20, patience=20)
    net, info = train_network(d.features, y, config)
    val = np.random.default_rng(3).permutation(len(y))[:info["val_samples"]]
    acc = np.mean((net.gamma(d.features[val]) < 0) == y[val])
    assert acc == pytest.approx(info["val_accuracy"], abs=1.5 / len(val))


def test_a_study_variant_is_judged_by_bucket_and_resumes(data, tmp_path, monkeypatch):
    import json

    monkeypatch.chdir(tmp_path)  # held-out sets: the committed ones only (no data/test)

    from sca_gym.learning.study import Variant, bucket_metrics, rescore, run_variant, study_table

    # bucket accuracy by hand: collided 0.004 and 0.02-free, near 0.03, free 0.07
    m = bucket_metrics(np.array([-1.0, 2.0, -3.0, 4.0]), np.array([0.004, 0.02, 0.03, 0.07]),
                       0.01)
    assert m["collided_accuracy"] == 1.0 and m["near_accuracy"] == 0.5
    assert m["free_accuracy"] == 1.0 and m["accuracy"] == 0.75
    variant = Variant("tiny", 4, data[0], records=900, hidden=(8, 8, 4), max_epochs=3)
    result = run_variant(variant, str(tmp_path))
    assert result["records"] == 900 and {"balanced", "uniform"} <= set(result["tests"])
    assert result["tests"]["uniform"]["samples"] == 20000
    same = json.dumps(result, sort_keys=True)  # (NaN buckets: compare as JSON)
    assert json.dumps(run_variant(variant, str(tmp_path)), sort_keys=True) == same
    assert rescore(str(tmp_path)) == [str(tmp_path / "sm04-tiny.json")]
    assert json.dumps(json.loads((tmp_path / "sm04-tiny.json").read_text()),
                      sort_keys=True) == same
    assert "| 4 | tiny | exact | 0k |" in study_table(str(tmp_path))
    with pytest.raises(ValueError, match="fewer than"):
        run_variant(Variant("big", 4, data[0], records=10**6), str(tmp_path))


def test_a_recipe_sets_training_options_per_submodel(tmp_path):
    # options_of overrides any option for one submodel, its folder included; a set's
    # train_of overrides them for that set's network alone
    from sca_gym.learning.recipe import Recipe

    path = tmp_path / "recipe.json"
    path.write_text(json.dumps({
        "train": {"size": 300, "seed": 0, "at_limits": 0.25, "folder": "train-at-limits",
                  "size_of": {"1": 600},
                  "options_of": {"1": {"at_limits": 0.0, "folder": "train"}}},
        "tests": {}, "sets": {"nn-1cm": {"margin": 0.01, "submodels": [1, 4], "train_of": {
            "1": {"size": 1200, "folder": "train-large"}}}, "nn-3cm": {
                "margin": 0.03, "submodels": [1]}}}))
    recipe = Recipe.read(str(path))
    assert recipe.train_options(1) == {"size": 600, "seed": 0, "at_limits": 0.0}
    assert recipe.train_options(4) == {"size": 300, "seed": 0, "at_limits": 0.25}
    assert recipe.train_folder("data", 1) == os.path.join("data", "train", "sm01")
    assert recipe.train_folder("data", 4) == os.path.join("data", "train-at-limits", "sm04")
    assert recipe.train_options(1, "nn-1cm") == {"size": 1200, "seed": 0, "at_limits": 0.0}
    assert recipe.train_folder("data", 1, "nn-1cm") == os.path.join("data", "train-large",
                                                                      "sm01")
    assert recipe.train_options(1, "nn-3cm") == recipe.train_options(1)
    assert recipe.train_options(4, "nn-1cm") == recipe.train_options(4)


def _rebuild_command(tmp_path, recipe: dict):
    """The recipe written under tmp_path, and the sca-gym rebuild argv that runs it."""
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    out, data = tmp_path / "models", tmp_path / "data"
    return path, out, data, ["rebuild", "--recipe", str(path), "--out", str(out),
                             "--data-root", str(data), "--workers", "1", "--quiet"]


def test_a_recipe_rebuilds_its_models_and_resumes_without_retraining(tmp_path, capsys):
    # The recipe is the whole making of a model collection: datasets, packed test sets,
    # one network per submodel at its own widths, metrics in the cards; run twice, the
    # second run trains nothing.
    recipe = {"train": {"size": 300, "seed": 0, "chunk_size": 100, "at_limits": 0.25,
                        "folder": "train-at-limits", "size_of": {"9": 400}},
              "tests": {"balanced": {"size": 200, "seed": 1000, "chunk_size": 100},
                        "collided": {"size": 50, "seed": 1100, "chunk_size": 50,
                                     "balance": "none", "ratios": [1, 0, 0], "budget": 500}},
              "sets": {"nn-1cm": {"margin": 0.01, "submodels": [9], "mirrored": [10],
                                  "hidden": [8, 4], "max_epochs": 3, "max_minutes": 2,
                                  "restarts_of": {"9": 2}, "tnr_of": {"9": 0.99},
                                  "also_judged_at": [0.03]}}}
    path, out, data, argv = _rebuild_command(tmp_path, recipe)
    assert main(argv) == 0
    card_path = out / "nn-1cm" / "sm09.json"
    card = json.loads(card_path.read_text())
    assert card["architecture"]["widths"] == [9, 8, 4, 2]
    assert card["dataset"]["records"] == 400
    assert card["ground_truth"] == {"geometry": "exact", "collided_below_m": 0.01,
                                    "sampling": "perturbation", "at_limits": 0.25}
    assert card["metrics"]["balanced"]["sampling"] == "perturbation"
    # uniform postures that collide: every record collided; not judged at 3 cm, where
    # they would be a biased sample of the collided postures
    collided = card["metrics"]["collided"]
    assert collided["samples"] == 50 and collided["TN"] + collided["FP"] == 1.0  # free: positive
    assert "collided_truth_3cm" not in card["metrics"]
    assert "balanced_truth_3cm" in card["metrics"]
    assert "--size 400" in card["recipe"]["dataset_command"]
    assert "--at-limits 0.25" in card["recipe"]["dataset_command"]
    assert card["dataset"]["path"] == str(data / "train-at-limits" / "sm09")
    assert card["training"]["config"]["max_minutes"] == 2
    # its command reproduces the training: the set's budget besides the defaults
    assert ("--max-epochs 3 --max-minutes 2 --restarts 2 --tnr 0.99 --out"
            in card["training"]["command"])
    assert card["training"]["calibration"]["after"]["TNR"] >= 0.99
    assert (out / "testsets" / "sm09-balanced.npz").exists()
    assert (out / "testsets" / "sm10-balanced.npz").exists()  # judged through 9's network
    assert json.loads((out / "nn-1cm" / "set.json").read_text()) == {"margin_m": 0.01,
                                                                      "mirrored": [10]}
    trained = card["training"]["seconds"]
    assert main(argv) == 0
    assert json.loads(card_path.read_text())["training"]["seconds"] == trained
    assert "nn-1cm submodel  9: balanced" in capsys.readouterr().out
    recipe["tests"]["balanced"]["seed"] = 1001  # the packed set no longer fits the recipe
    path.write_text(json.dumps(recipe))
    assert main(argv) == 2
    assert "other options than the recipe's (seed: 1000 != 1001)" in capsys.readouterr().err


def test_a_recipe_trains_networks_on_named_point_distances(tmp_path):
    # method_of / point_pairs_of: submodel 8 (leg vs leg) on its joints and three
    # distances; the cards name them, and other pairs in the recipe mean a retraining.
    pairs = ["l_foot:0|r_foot:0", "l_ankle_1|r_ankle_1", "l_upper_leg|r_foot:7"]
    recipe = {"train": {"size": 300, "seed": 0, "chunk_size": 100},
              "tests": {"balanced": {"size": 200, "seed": 1000, "chunk_size": 100}},
              "sets": {"nn-1cm": {"margin": 0.01, "submodels": [8], "hidden": [8, 4],
                                  "method_of": {"8": "nn-points"},
                                  "point_pairs_of": {"8": pairs},
                                  "max_epochs": 3, "max_minutes": 2}}}
    path, out, data, argv = _rebuild_command(tmp_path, recipe)
    assert main(argv) == 0
    card = json.loads((out / "nn-1cm" / "sm08.json").read_text())
    assert card["method"] == "nn-points"
    assert card["architecture"]["point_pairs"] == pairs
    assert card["architecture"]["widths"] == [len(card["features"]) + 3, 8, 4, 2]
    assert "--point-pairs" in card["training"]["command"]
    assert 0.0 <= card["metrics"]["balanced"]["accuracy"] <= 1.0
    recipe["sets"]["nn-1cm"]["point_pairs_of"]["8"] = pairs[:2]
    path.write_text(json.dumps(recipe))
    assert main(argv) == 0
    card = json.loads((out / "nn-1cm" / "sm08.json").read_text())
    assert card["architecture"]["point_pairs"] == pairs[:2]


def test_a_recipe_trains_on_an_extra_part_drawn_around_the_pickup_postures(tmp_path):
    # extra_of: submodel 2's network trains on its uniform set and on a part drawn around
    # the plain pick-up IK's postures (and their mirror images); the card names both
    # parts and the commands that make the extra one, which reproduce it by hand.
    import shlex

    from sca_gym.dataset import load_dataset

    anchors = {"pickup": {"boxes": 3, "seed": 1, "mirror": True}}
    recipe = {"train": {"size": 300, "seed": 0, "chunk_size": 100},
              "tests": {"balanced": {"size": 200, "seed": 1000, "chunk_size": 100}},
              "sets": {"nn-1cm": {"margin": 0.01, "submodels": [2], "hidden": [8, 4],
                                  "extra_of": {"2": [{"folder": "around-pickup", "size": 200,
                                                      "seed": 7, "chunk_size": 100,
                                                      "spread": [0.01, 0.05],
                                                      "anchors": anchors}]},
                                  "max_epochs": 3, "max_minutes": 2}}}
    path, out, data, argv = _rebuild_command(tmp_path, recipe)
    assert main(argv) == 0
    card_path = out / "nn-1cm" / "sm02.json"
    card = json.loads(card_path.read_text())
    part = str(data / "around-pickup" / "sm02")
    assert card["dataset"]["records"] == 500
    assert [p["records"] for p in card["dataset"]["parts"]] == [300, 200]
    assert card["ground_truth"]["parts"][1]["spread"] == [0.01, 0.05]
    assert shlex.split(card["training"]["command"])[4:7] == ["--data", str(data / "train"
                                                                           / "sm02"), part]
    postures, made = card["recipe"]["extra_commands"]
    assert "--mirror" in postures and "--around" in made
    by_hand = tmp_path / "by-hand"
    assert main(shlex.split(postures)[1:]) == 0
    assert main([*shlex.split(made.replace(part, str(by_hand)))[1:], "--workers", "1",
                 "--quiet"]) == 0
    assert load_dataset(str(by_hand)).content_hash == load_dataset(part).content_hash
    trained = card["training"]["seconds"]
    assert main(argv) == 0  # up to date: nothing is trained again
    assert json.loads(card_path.read_text())["training"]["seconds"] == trained
    # the same anchors kept as a file beside the recipe draw the same part: the network
    # is up to date, and the card's one command draws the part around the file
    (path.parent / "anchors").mkdir()
    shutil.copy(os.path.join(part, "anchors.npz"), path.parent / "anchors" / "pickup.npz")
    extra = recipe["sets"]["nn-1cm"]["extra_of"]["2"][0]
    extra.update(folder="around-file", anchors={"file": "anchors/pickup.npz"})
    path.write_text(json.dumps(recipe))
    assert main(argv) == 0
    card = json.loads(card_path.read_text())
    assert card["training"]["seconds"] == trained
    assert load_dataset(str(data / "around-file" / "sm02")).content_hash == load_dataset(
        part).content_hash
