"""Learning curves over seeds and the safe-RL parity verdict (``sca-gym plot curves``)."""

import json
import runpy
from pathlib import Path

import pytest

from sca_gym.plots.curves import parity, read_runs, summarize

PARITY = Path(__file__).parents[1] / "examples" / "rl_parity.py"


def _write_run(root: Path, series: str, seed: int, points: list[tuple]) -> None:
    run = root / series / f"seed{seed}"
    run.mkdir(parents=True)
    curve = [{"timesteps": t, "episodes": 10, "success_rate": s,
              "collision_steps_per_episode": c, "return": -10.0 * (1 - s)}
             for t, s, c in points]
    (run / "curve.json").write_text(json.dumps(curve))
    (run / "eval.json").write_text(json.dumps({"eval": curve[-1]}))


def test_seeds_are_summarized_per_step_and_parity_is_judged_on_the_final_evaluation(
        tmp_path):
    _write_run(tmp_path, "Reach", 0, [(100, 0.2, 8.0), (200, 0.6, 6.0)])
    _write_run(tmp_path, "Reach", 1, [(100, 0.4, 10.0), (200, 0.8, 10.0)])
    _write_run(tmp_path, "ReachSafe", 0, [(100, 0.2, 0.0), (200, 0.66, 0.1)])
    _write_run(tmp_path, "ReachSafe", 1, [(100, 0.2, 0.0), (200, 0.66, 0.1)])
    summary = {k: summarize(v) for k, v in read_runs(str(tmp_path)).items()}
    reach = summary["Reach"]
    assert reach["timesteps"] == [100, 200]
    assert reach["success_rate"][1]["mean"] == pytest.approx(0.7)
    assert (reach["success_rate"][1]["min"], reach["success_rate"][1]["max"]) == (0.6, 0.8)
    assert reach["final"]["collision_steps_per_episode"]["per_seed"] == [6.0, 10.0]
    verdict = parity(summary, "Reach", "ReachSafe")
    # success 0.66 against 0.70: within 0.05; collisions 8.0 / 0.1 = 80x fewer
    assert verdict["success_gap"] == pytest.approx(-0.04)
    assert verdict["success_ok"] and verdict["collision_ok"]
    assert verdict["collision_ratio"] == pytest.approx(80.0)
    strict = parity(summary, "Reach", "ReachSafe", tolerance=0.03, factor=100)
    assert not strict["success_ok"] and not strict["collision_ok"]
    _write_run(tmp_path, "ReachSafer", 0, [(100, 0.2, 0.0), (200, 0.7, 0.0)])
    safer = {k: summarize(v) for k, v in read_runs(str(tmp_path)).items()}
    none = parity(safer, "Reach", "ReachSafer")  # no collision step with the filter
    assert none["collision_ratio"] is None and none["collision_ok"]
    json.loads(json.dumps(none), parse_constant=pytest.fail)  # strict JSON: no Infinity


def test_an_unfinished_series_is_named(tmp_path):
    _write_run(tmp_path, "Reach", 0, [(100, 0.2, 8.0)])
    _write_run(tmp_path, "ReachSafe", 0, [(100, 0.2, 0.0)])
    (tmp_path / "ReachSafe" / "seed0" / "eval.json").unlink()
    summary = {k: summarize(v) for k, v in read_runs(str(tmp_path)).items()}
    with pytest.raises(ValueError, match="ReachSafe"):
        parity(summary, "Reach", "ReachSafe")
    with pytest.raises(FileNotFoundError, match="SERIES/seedK"):
        read_runs(str(tmp_path / "nothing"))


def test_the_parity_study_trains_what_is_missing_and_plots(tmp_path, capsys):
    # a finished run (here written by hand, in a baseline study) is copied in and kept;
    # the missing one is trained for real, with the filter's variant
    base, root = tmp_path / "base", tmp_path / "runs"
    _write_run(base, "ICubReach-v0", 0, [(100, 0.0, 3.0), (200, 0.0, 4.0)])
    kept = (base / "ICubReach-v0" / "seed0" / "curve.json").read_text()
    study = runpy.run_path(str(PARITY))["main"]
    assert study(["--algo", "sac", "--timesteps", "200", "--eval-freq", "100",
                  "--eval-episodes", "1", "--seeds", "0", "--root", str(root),
                  "--baseline", str(base), "--filtered-kwargs", '{"penalty": 0.5}']) == 0
    assert (root / "ICubReach-v0" / "seed0" / "curve.json").read_text() == kept
    trained = root / "ICubReachSafe-v0" / "seed0"
    assert (trained / "model.zip").exists() and (trained / "train.log").exists()
    assert json.loads((trained / "eval.json").read_text())["env_kwargs"] == {"penalty": 0.5}
    result = json.loads((root / "curves.json").read_text())
    assert (root / "curves.png").stat().st_size > 10_000
    assert result["series"]["ICubReachSafe-v0"]["timesteps"][:2] == [100, 200]
    assert result["parity"]["seeds"] == [1, 1]
    assert "parity: success" in capsys.readouterr().out
