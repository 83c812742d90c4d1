"""The sca-gym command line."""

import subprocess
import sys

from sca_gym.cli import main


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sca_gym.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_help_lists_subcommands():
    out = run("--help")
    assert out.returncode == 0
    for command in ("info", "pairs", "symmetry", "demo", "bench"):
        assert command in out.stdout


def test_info_prints_joints_and_submodels(capsys, robot):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "neck held at 0" in out
    for name, lo, hi in zip(robot.joint_names, robot.lower, robot.upper, strict=True):
        assert any(name in line and f"{lo:.4f}" in line and f"{hi:.4f}" in line
                   for line in out.splitlines()), name
    lines = [line for line in out.splitlines() if line.strip()[:3].strip().isdigit()]
    assert len(lines) >= 29 + 10
    assert "left arm vs right arm" in out and "features: l_shoulder_pitch" in out


def test_unknown_model_is_a_clear_error():
    out = run("--model", "iCubMoon", "info")
    assert out.returncode == 2
    assert "unknown iCub model 'iCubMoon'" in out.stderr
    assert "Traceback" not in out.stderr


def test_pairs_command_writes_a_small_report(tmp_path):
    out_file = tmp_path / "pairs.json"
    assert main(["pairs", "--samples", "6", "--out", str(out_file)]) == 0
    import json

    report = json.loads(out_file.read_text())
    assert report["criteria"]["always_close"]["samples"] == 6
    assert len(report["submodels"]) == 10
