"""What the command modules share: output folders, the robot option, help texts."""

from __future__ import annotations

import argparse
import os


def robot_of(args: argparse.Namespace):
    from ..robot import ICub

    return ICub(args.model)


RESULTS = "results"  #: default output folder (git-ignored): no command overwrites shipped files


def shipped_or_results(robot, out: str | None, filename: str, replace: bool) -> str:
    """Where a command that can remake a shipped file writes: ``out``, or the shipped
    file itself only with ``--replace-shipped``, else ``results/<filename>``."""
    from ..collision_pairs import model_dir

    if out:
        return out
    if replace:
        return os.path.join(model_dir(robot), filename)
    os.makedirs(RESULTS, exist_ok=True)
    return os.path.join(RESULTS, filename)


def save_report(robot, report: dict, args: argparse.Namespace, filename: str) -> str:
    """Write a report where :func:`shipped_or_results` says."""
    from ..io import write_json

    path = shipped_or_results(robot, args.out, filename, args.replace_shipped)
    write_json(report, path)
    return path


#: help of options that read the same in every command
COMMON_HELP = {
    "--seed": "random seed",
    "--submodel": "submodel number, 1 to 10 (paper Table I)",
    "--samples": "uniform postures sampled",
    "--backend": "local worker processes, or Ray tasks",
    "--chunk-size": "records per chunk file (the unit of resuming)",
    "--method": "nn: the paper's network; svm, sparse-svm: its kernel baselines",
    "--max-epochs": "training stops after this many epochs",
    "--max-minutes": "training stops after this many minutes",
    "--methods": "methods to run",
    "--repetitions": "train/test splits (the paper: 5)",
    "--test-size": "test records per split",
    "--submodels": "only these submodels (default: all ten)",
    "--margin": "collided threshold of the models: a model set name (1cm, 3cm) or metres",
    "--joints": "the two joints on the axes",
    "--resolution": "grid points per axis",
    "--mesh-resolution": "grid points per axis of the exact mesh boundary",
    "--models": "shipped model set name or a model folder",
    "--out": "output file",
    "--postures": "postures timed",
    "--quiet": "no progress bar",
}


class DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it says it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("%(default)" not in text and "default" not in text
                and action.default is not None and action.default is not False
                and action.default is not argparse.SUPPRESS and action.option_strings):
            text += " (default: %(default)s)"
        return text


def document(parser: argparse.ArgumentParser) -> None:
    """Give every option a help text and every parser the defaults formatter."""
    parser.formatter_class = DefaultsFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                document(sub)
        elif action.help is None and action.option_strings:
            action.help = COMMON_HELP.get(action.option_strings[0], "")

