"""Benchmarks and figures run end to end (tiny sizes; speed is measured by the CLI)."""

import json
import os

import numpy as np
import pytest

from sca_gym import SUBMODELS
from sca_gym.cli import main
from sca_gym.learning import BoundaryModel, Network
from sca_gym.learning.model import make_card


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory, robot):
    """Ten random networks with valid cards: a stand-in model set."""
    folder = str(tmp_path_factory.mktemp("models"))
    rng = np.random.default_rng(0)
    for sm in SUBMODELS:
        widths = (sm.dim, 50, 30, 10, 2)
        pairs = list(zip(widths, widths[1:], strict=False))
        net = Network([rng.normal(size=(o, i)) / np.sqrt(i) for i, o in pairs],
                      [rng.normal(size=o) for o in widths[1:]])
        BoundaryModel(net, make_card(robot, sm.number, 0.01, 0.05, "nn", net)).save(folder)
    return folder


def test_bench_checkers_writes_table_json_and_png(model_dir, tmp_path, capsys):
    out, png = str(tmp_path / "c.json"), str(tmp_path / "c.png")
    assert main(["bench", "checkers", "--postures", "3", "--batch", "3000", "--models",
                 model_dir, "--out", out, "--plot", png]) == 0
    report = json.load(open(out))
    rows = report["checkers"]
    for name in ("mesh exact", "mesh cascade", "pybullet getClosestPoints",
                 "learned numpy single (Gamma+grad)", "learned numba single (Gamma+grad)",
                 "learned numba single float32 (Gamma+grad)",
                 "learned numba single float32, warm loop", "learned numpy batch",
                 "learned numpy batch float32",
                 "learned torch batch cpu float32"):
        assert rows[name]["per_posture_s"] > 0, name
    assert rows["mesh exact"]["label_accuracy"] == 1.0
    assert rows["mesh cascade"]["label_accuracy"] == 1.0  # cascade labels are exact
    assert rows["learned numpy batch"]["postures_per_s"] > 0
    assert rows["learned numpy batch float32"]["postures_per_s_with_grad"] > 0
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "speed" not in capsys.readouterr().err


def test_plot_slice_draws_gamma_and_the_true_boundary(model_dir, tmp_path, capsys):
    png = str(tmp_path / "s.png")
    assert main(["plot", "slice", "--submodel", "4", "--joints", "l_shoulder_pitch",
                 "l_shoulder_roll", "--resolution", "12", "--mesh-resolution", "4",
                 "--models", model_dir, "--out", png]) == 0
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "agree on" in capsys.readouterr().out
    assert main(["plot", "slice", "--submodel", "4", "--joints", "r_elbow", "l_elbow",
                 "--models", model_dir, "--out", png]) == 2
    assert "not in it: ['r_elbow']" in capsys.readouterr().err


def test_bench_dataset_measures_every_submodel(tmp_path, capsys):
    out = str(tmp_path / "d.json")
    assert main(["bench", "dataset", "--records", "40", "--out", out]) == 0
    report = json.load(open(out))
    assert sorted(map(int, report["per_submodel"])) == list(range(1, 11))
    assert all(r["balanced"]["records"] == 40 for r in report["per_submodel"].values())


def test_bench_ik_reports_table_iii_with_pictures(tmp_path, capsys):
    out = tmp_path / "ik.json"
    assert main(["bench", "ik", "--trials", "4", "--timing-trials", "1", "--quiet",
                 "--out", str(out), "--plot", str(tmp_path / "ik.png"),
                 "--pictures", str(tmp_path / "pics")]) == 0
    report = json.loads(out.read_text())
    assert set(report["methods"]) == {"none-15", "learned-15", "learned-15-rows",
                                      "jacobian-15", "jacobian-30"}
    assert report["damping"] == 0.02
    assert report["models"] == "icub_v2_5/nn-1cm"  # a shipped set, by its name
    for row in report["methods"].values():
        assert set(row["median_ms"]) == {"daqp", "osqp", "proxsuite"}
        assert row["median_ms_warm"] > 0
        assert 0 <= row["r_c"] <= 1 and row["d_cm"] > 0
    assert report["methods"]["none-15"]["r_c"] > report["methods"]["learned-15"]["r_c"]
    assert (tmp_path / "ik.png").stat().st_size > 10_000
    assert len(report["pictures"]) == 2 and all(os.path.exists(p) for p in report["pictures"])
    assert "learned-15" in capsys.readouterr().out


def test_render_posture_draws_collided_links_red(tmp_path, capsys):
    import matplotlib.image as mpimg

    path = tmp_path / "zero.png"
    assert main(["render-posture", "--posture", "zero", "--out", str(path)]) == 0
    assert "collided:" in capsys.readouterr().out
    img = mpimg.imread(path)
    red = (img[..., 0] > 0.8) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)
    assert red.sum() > 500


def test_bench_env_compares_filtered_and_unfiltered(tmp_path, capsys):
    from sca_gym.benchmarks.env import run

    report = run(episodes=2, timing_episodes=1, out=str(tmp_path / "env.json"),
                 plot=str(tmp_path / "env.png"), progress=False)
    for row in report["envs"].values():
        assert row["unfiltered"]["steps"] >= 2 and row["filtered"]["fallbacks"] >= 0
        assert set(row["filter_ms"]) == {"default", "daqp QP", "osqp QP", "proxsuite QP"}
        # the same seeded episodes in both runs
        assert row["filtered"]["episodes"] == row["unfiltered"]["episodes"] == 2
        assert row["steps_per_s_ratio"] == pytest.approx(
            row["filtered"]["steps_per_s"] / row["unfiltered"]["steps_per_s"])
        if row["overlap"]:  # the default filter, and the same filter without the overlap
            # with the same actions, so the same collisions
            assert (row["filtered, no overlap"]["collision_steps_per_episode"]
                    == row["filtered"]["collision_steps_per_episode"])
        held = row["constant_action"]
        # (episodes end at success, so the step counts may differ)
        assert held["filtered"]["episodes"] == held["unfiltered"]["episodes"] == 2
    assert (tmp_path / "env.png").exists()
    # by default the safe envs' filter, as gym.make("sca_gym/ICubReachSafe-v0") gives it
    from sca_gym.envs.safe import SAFE_FILTER

    assert report["models"] == f"icub_v2_5/nn-{SAFE_FILTER['boundary']}"
    assert report["gamma_margin"] == {str(k): v for k, v in SAFE_FILTER["margin"].items()}


def test_bench_plan_writes_ompl_logs_json_and_png(tmp_path, capsys):
    import shutil
    import subprocess
    import sys

    from sca_gym.benchmarks.plan import run

    report = run(runs=1, time_limit=1.0, mesh_time_limit=5.0, names=["arms-1"],
                 out_dir=str(tmp_path), progress=False)
    assert report["queries"] == ["arms-1"] and report["runs"] == 1
    assert report["models"] == os.path.join("models", "icub_v2_5", "nn-1cm")
    assert {"learned/RRTConnect", "learned-guided/GuidedRRTConnect",
            "mesh/RRTConnect"} <= set(report["summary"])
    assert report["summary"]["learned-guided/GuidedRRTConnect"]["sampler_calls"] > 0
    assert (tmp_path / "plan.png").exists() and (tmp_path / "plan.json").exists()
    log = tmp_path / "arms-1-learned.log"
    stats = shutil.which("ompl_benchmark_statistics",
                         path=os.path.dirname(sys.executable))
    out = subprocess.run([stats, str(log), "-d", str(tmp_path / "b.db")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and (tmp_path / "b.db").stat().st_size > 0
    assert "RRTConnect median solve time" in capsys.readouterr().out
    # the reported times are OMPL's own, read back from the same runs' log
    import sqlite3

    from sca_gym.benchmarks.ompl_log import read_log

    db = sqlite3.connect(tmp_path / "b.db")
    arena = dict(db.execute("SELECT plannerConfigs.name, runs.time FROM runs JOIN "
                            "plannerConfigs ON runs.plannerid = plannerConfigs.id"))
    logged = read_log(str(log))
    learned = [r for r in report["runs_detail"] if r["config"] == "learned"]
    for rec in learned:  # (OMPL's BIT* logs itself as kBITstar; one row per planner here)
        assert rec["solve_time"] == logged[rec["ompl_planner"]][0]["time"]
        assert (rec["simplification_time"]
                == logged[rec["ompl_planner"]][0]["simplification time"])
    assert "learned/BITstar" in report["summary"] and "kBITstar" in logged
    assert arena["geometric_RRTConnect"] == pytest.approx(
        next(r["solve_time"] for r in learned if r["planner"] == "RRTConnect"))
    s = report["summary"]["learned/RRTConnect"]
    assert s["median_total_s"] == pytest.approx(s["median_solve_s"]
                                                + s["median_simplification_s"])


def test_a_report_names_a_model_folder_as_given():
    from sca_gym.boundary.boundary import models_label

    assert models_label("icub_v2_5", "3cm") == "icub_v2_5/nn-3cm"
    assert models_label("models/icub_v2_5/nn-3cm", "1cm") == "models/icub_v2_5/nn-3cm"


def test_bench_plan_checks_with_the_named_model_set(tmp_path):
    # --models: the learned checker's networks come from that folder (here the 3 cm
    # set, whose Gamma refuses more postures near the body than the 1 cm one's)
    from sca_gym.benchmarks.plan import run

    report = run(runs=1, time_limit=0.5, names=["arms-1"], out_dir=str(tmp_path),
                 progress=False, configs=["learned"], models="models/icub_v2_5/nn-3cm")
    assert report["models"] == os.path.join("models", "icub_v2_5", "nn-3cm")
    assert json.loads((tmp_path / "plan.json").read_text())["models"] == report["models"]
    settings = json.loads((tmp_path / "partial.json").read_text())["settings"]
    assert settings["models"] == "models/icub_v2_5/nn-3cm"


def test_bench_widths_times_each_width_against_the_first(tmp_path, capsys):
    out = str(tmp_path / "w.json")
    assert main(["bench", "widths", "--postures", "4", "--rounds", "2", "--out", out]) == 0
    report = json.loads(open(out).read())
    assert list(report["widths"])[0] == "50-30-10"
    assert report["widths"]["50-30-10"]["ratio_to_first"] == 1.0
    assert all(r["median_us"] > 0 for r in report["widths"].values())
    assert "128-64-32" in capsys.readouterr().out
    assert "96-48-24 on 1, 2, 3" in report["widths"]
