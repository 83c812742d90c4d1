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


def test_commands_never_overwrite_shipped_files_by_default(tmp_path, monkeypatch, robot):
    import hashlib
    import os

    from sca_gym.collision_pairs import PAIRS_FILE, model_dir

    shipped = os.path.join(model_dir(robot), PAIRS_FILE)
    before = hashlib.sha256(open(shipped, "rb").read()).hexdigest()
    monkeypatch.chdir(tmp_path)
    assert main(["pairs", "--samples", "4"]) == 0
    assert (tmp_path / "results" / PAIRS_FILE).exists()
    assert hashlib.sha256(open(shipped, "rb").read()).hexdigest() == before


def test_help_shows_every_option_with_a_text_and_its_default():
    import argparse

    from sca_gym.cli import build_parser

    def walk(parser):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)
            elif action.option_strings and action.dest != "help":
                yield parser, action

    for parser, action in walk(build_parser()):
        assert action.help, (parser.prog, action.option_strings)
        text = parser.formatter_class(parser.prog)._get_help_string(action)
        if action.default is not None and action.default is not False:
            assert "default" in text, (parser.prog, action.option_strings)
    out = run("bench", "ik", "--help").stdout
    assert "(default: 1000)" in " ".join(out.split())


def test_a_slice_without_a_boundary_is_drawn_and_said(tmp_path, capsys):
    png = str(tmp_path / "s.png")
    assert main(["plot", "slice", "--submodel", "1", "--joints", "l_shoulder_pitch",
                 "r_shoulder_pitch", "--resolution", "8", "--mesh-resolution", "3",
                 "--out", png]) == 0
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "holds no learned boundary" in capsys.readouterr().out


def test_a_dataset_is_drawn_around_the_pickup_postures_from_the_command_line(tmp_path,
                                                                            capsys, robot):
    import numpy as np

    postures = tmp_path / "pickup.npy"
    assert main(["pickup-postures", "--boxes", "2", "--seed", "1", "--mirror", "--out",
                 str(postures)]) == 0
    q = np.load(postures)
    assert q.shape == (60, 29)  # 2 boxes x 15 iterates, and their mirror images
    np.testing.assert_allclose(robot.mirror(q[:30]), q[30:])
    out = tmp_path / "sm02"
    assert main(["dataset", "--submodel", "2", "--size", "100", "--chunk-size", "100",
                 "--around", str(postures), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    assert "100 records" in capsys.readouterr().out
    # the folder's anchors.npz draws the same dataset again; another submodel's refuses it
    from sca_gym.dataset import load_dataset

    again = tmp_path / "again"
    assert main(["dataset", "--submodel", "2", "--size", "100", "--chunk-size", "100",
                 "--around", str(out / "anchors.npz"), "--out", str(again), "--workers",
                 "1", "--quiet"]) == 0
    assert load_dataset(str(again)).content_hash == load_dataset(str(out)).content_hash
    assert main(["dataset", "--submodel", "1", "--size", "100", "--around",
                 str(out / "anchors.npz"), "--out", str(tmp_path / "sm01")]) == 2
    assert "this submodel's are (N, 14) float32" in capsys.readouterr().err
    q[5, 0] = 3.0  # torso pitch beyond its limit
    np.save(tmp_path / "bad.npy", q)
    assert main(["dataset", "--submodel", "2", "--size", "100", "--around",
                 str(tmp_path / "bad.npy"), "--out", str(tmp_path / "bad")]) == 2
    assert "anchor 5: joint torso_pitch" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # nothing was written
