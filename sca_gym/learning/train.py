"""Training the boundary network of one submodel (paper Section IV-C).

Cross-entropy on the two outputs (collided, free) of the 50-30-10 tanh network, with
Adam on mini-batches, the learning rate halved when the validation loss stalls, and
validation-based stopping: training ends when validation accuracy has not improved
for ``patience`` epochs (or at ``max_epochs`` / ``max_minutes``), and the weights of the
best validation epoch are kept. The validation split is drawn from the training data
with the seed; the held-out test sets are never seen. Deterministic under a seed on a
given device and thread count, across interruptions too: a run keeps a checkpoint and
resumes from it (:mod:`sca_gym.learning.checkpoint`).

A training can end on a plateau: one of Table VI's five splits of submodel 7 stops at
0.972 from its seed and at 0.991-0.992 from two others, on the same rows, and its
validation accuracy tells them apart (docs/accuracy-study.md). ``restarts`` trains from
that many initialisations (seeds ``seed``, ``seed + 1000``, ...; the validation rows
stay those of ``seed``) and keeps the best by validation accuracy.

The network is trained on centred inputs ``u = 2x - 1`` in [-1, 1] (better conditioned
for tanh units: measured +2 points of accuracy at equal epochs on submodel 1), and the
centring is folded back into the first layer, ``W1' = 2 W1``, ``b1' = b1 - W1 1``, so
the saved network takes the paper's features ``x`` in [0, 1] unchanged.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from .calibration import calibrate_tnr
from .checkpoint import (
    CHECKPOINT_MINUTES,
    checkpoint_path,
    load_checkpoint,
    remove_checkpoints,
    restart_checkpoints,
    run_identity,
    save_checkpoint,
)
from .network import HIDDEN, Network


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of :func:`train_network` (defaults used for the shipped models)."""

    seed: int = 0
    hidden: tuple[int, ...] = HIDDEN
    val_share: float = 0.1
    batch_size: int = 2048
    lr: float = 3e-3
    max_epochs: int = 400
    patience: int = 40
    max_minutes: float = 15.0
    schedule: str = "plateau"  #: "plateau" (halve on stalls) or "cosine" (to 0 at max_epochs)
    device: str = "auto"  #: "auto" (CUDA when present), "cpu" or "cuda"
    restarts: int = 1  #: initialisations tried, the best by validation accuracy kept
    tnr: float | None = None  #: Gamma's zero moved to this validation TNR (calibration.py)

    def to_dict(self) -> dict:
        """The options less ``restarts=1`` and ``tnr=None``: earlier records compare."""
        unset = (("restarts", 1), ("tnr", None))
        return {k: v for k, v in asdict(self).items() if (k, v) not in unset}


def _device(name: str):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' asked for, but torch sees no CUDA device")
    return torch.device(name)


def train_network(features: np.ndarray, collided: np.ndarray,
                  config: TrainConfig | None = None, progress: bool = False,
                  checkpoint: str | None = None,
                  checkpoint_minutes: float = CHECKPOINT_MINUTES,
                  log=print) -> tuple[Network, dict]:
    """Train on features (N, dim) in [0, 1] and labels ``collided`` (N,) bool.

    With ``checkpoint`` (a file path), the run's state is saved there every
    ``checkpoint_minutes`` and after the last epoch, and a run that finds a checkpoint
    of the same data and options goes on from it (:mod:`sca_gym.learning.checkpoint`);
    the caller removes the file (:func:`restart_checkpoints`: one per restart) once the
    result is saved. ``max_minutes`` counts the minutes of all the runs of one
    initialisation together.

    Returns the network of the best validation epoch and a history dict (epochs,
    seconds, best validation accuracy, per-epoch losses, the epochs a run resumed
    after; with restarts, each initialisation's seed, validation accuracy, epochs and
    seconds, and which was kept)."""
    config = config or TrainConfig()
    x = np.asarray(features, dtype=np.float32)
    y = np.asarray(collided, dtype=bool)
    if x.ndim != 2 or len(x) != len(y):
        raise ValueError(f"features {x.shape} and labels {y.shape} do not match")
    if y.all() or not y.any():
        raise ValueError("the training labels hold a single class; check the margin")
    if config.restarts < 1:
        raise ValueError(f"restarts must be at least 1, not {config.restarts}")
    runs = [_train_once(x, y, config, r, progress, path, checkpoint_minutes, log)
            for r, path in enumerate(restart_checkpoints(checkpoint, config.restarts))]
    kept = max(range(len(runs)), key=lambda r: runs[r][1]["val_accuracy"])  # first of ties
    network, info = runs[kept]
    if config.tnr is not None:  # on the validation rows, after the choice of restart
        val = _split(len(x), config)[0]
        info["calibration"] = calibrate_tnr(network, x[val], y[val], config.tnr)
    if config.restarts > 1:
        info["restarts"] = [{"init_seed": config.seed + RESTART_SEED_STEP * r,
                             **{k: i[k] for k in ("val_accuracy", "epochs", "seconds")}}
                            for r, (_, i) in enumerate(runs)]
        info["kept_restart"] = kept
    return network, info


#: initialisation r of a training with restarts starts from seed + r * RESTART_SEED_STEP
RESTART_SEED_STEP = 1000


def _split(n: int, config: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """(validation, training) rows of n records: drawn with ``config.seed``."""
    order = np.random.default_rng(config.seed).permutation(n)
    n_val = max(1, int(round(config.val_share * n)))
    return order[:n_val], order[n_val:]


def _train_once(x: np.ndarray, y: np.ndarray, config: TrainConfig, restart: int,
                progress: bool, checkpoint: str | None, checkpoint_minutes: float,
                log) -> tuple[Network, dict]:
    """One initialisation of :func:`train_network` (``restart`` 0 is the seed's own)."""
    import torch
    from torch import nn

    init_seed = config.seed + RESTART_SEED_STEP * restart
    torch.manual_seed(init_seed)
    val, train = _split(len(x), config)
    device = _device(config.device)
    target = torch.as_tensor(np.where(y, 0, 1), dtype=torch.long)  # 0 collided, 1 free
    u = 2.0 * x - 1.0  # centred inputs, folded back into layer 1 below
    xt, yt = torch.as_tensor(u[train]).to(device), target[train].to(device)
    xv, yv = torch.as_tensor(u[val]).to(device), target[val].to(device)

    widths = (x.shape[1], *config.hidden, 2)
    layers: list[nn.Module] = []
    for i in range(len(widths) - 1):
        layers.append(nn.Linear(widths[i], widths[i + 1]))
        if i < len(widths) - 2:
            layers.append(nn.Tanh())
    net = nn.Sequential(*layers).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    if config.schedule == "cosine":
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.max_epochs)
    elif config.schedule == "plateau":
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=8)
    else:
        raise ValueError(f"unknown schedule {config.schedule!r}; use plateau or cosine")
    loss_fn = nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(init_seed)

    best_acc, best_state, best_epoch, history, resumed = -1.0, None, 0, [], []
    identity = state = None
    if checkpoint is not None:
        identity = run_identity({**config.to_dict(), **({"restart": restart} if restart
                                                         else {})}, x, y)
        state = load_checkpoint(checkpoint, identity)
    t0 = time.perf_counter()
    if state is not None:
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        gen.set_state(state["gen"])
        best_acc, best_epoch, best_state = state["best_acc"], state["best_epoch"], state["best"]
        history, resumed = state["history"], [*state["resumed"], len(state["history"])]
        t0 -= state["seconds"]
        log(f"resuming {checkpoint} after epoch {len(history)} "
            f"({state['seconds'] / 60:.1f} min trained, best validation accuracy "
            f"{best_acc:.4f} at epoch {best_epoch})")

    def save() -> None:
        save_checkpoint(checkpoint, identity, {
            "net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
            "gen": gen.get_state(), "best_acc": best_acc, "best_epoch": best_epoch,
            "best": best_state, "history": history, "resumed": resumed,
            "seconds": time.perf_counter() - t0})

    saved_at = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.max_epochs, initial=len(history), unit="epoch",
                   desc="training" if config.restarts == 1 else
                   f"training {restart + 1}/{config.restarts}")
    def out_of_patience_or_time(epoch: int) -> bool:  # (max_epochs ends the range)
        return (epoch - best_epoch >= config.patience
                or time.perf_counter() - t0 > 60 * config.max_minutes)

    # a resumed run whose saved state had already stopped trains no further epoch
    stopped = bool(history) and out_of_patience_or_time(len(history))
    for epoch in () if stopped else range(len(history) + 1, config.max_epochs + 1):
        net.train()
        perm = torch.randperm(len(xt), generator=gen).to(device)
        total = 0.0
        for start in range(0, len(xt), config.batch_size):
            idx = perm[start:start + config.batch_size]
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(net(xt[idx]), yt[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        net.eval()
        with torch.no_grad():
            out = net(xv)
            val_loss = float(loss_fn(out, yv))
            val_acc = float((out.argmax(1) == yv).float().mean())
        if config.schedule == "plateau":
            sched.step(val_loss)
        else:
            sched.step()
        history.append({"epoch": epoch, "train_loss": total / len(xt), "val_loss": val_loss,
                        "val_accuracy": val_acc})
        if val_acc > best_acc:
            best_acc, best_epoch = val_acc, epoch
            best_state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
        if bar is not None:
            bar.set_postfix(val_acc=f"{val_acc:.4f}", best=f"{best_acc:.4f}")
            bar.update()
        stop = epoch == config.max_epochs or out_of_patience_or_time(epoch)
        if checkpoint is not None and (
                stop or time.perf_counter() - saved_at >= 60 * checkpoint_minutes):
            save()
            saved_at = time.perf_counter()
        if stop:
            break
    if bar is not None:
        bar.close()
    linear = [m for m in layers if isinstance(m, nn.Linear)]
    net.load_state_dict(best_state)
    weights = [m.weight.detach().cpu().double().numpy() for m in linear]
    biases = [m.bias.detach().cpu().double().numpy() for m in linear]
    biases[0] = biases[0] - weights[0].sum(axis=1)  # W1 (2x - 1) + b1 = 2 W1 x + b1 - W1 1
    weights[0] = 2.0 * weights[0]
    network = Network(weights, biases)
    info = {"epochs": len(history), "best_epoch": best_epoch, "val_accuracy": best_acc,
            "seconds": time.perf_counter() - t0, "train_samples": len(train),
            "val_samples": len(val), "device": str(device), "history": history,
            **({"resumed_after_epochs": resumed} if resumed else {})}
    return network, info


def _dataset_summary(paths: list[str], data) -> dict:
    m = data.manifest
    return {"path": paths[0] if len(paths) == 1 else paths,
            "content_hash": data.content_hash, "records": len(data),
            **({"parts": m["parts"]} if "parts" in m else {}),
            "config": m["config"], "config_key": m["config_key"], "counts": m["counts"],
            "departure_from_uniform": m.get("departure_from_uniform"),
            "code_version": m.get("code_version")}


def sampling(config) -> str:
    """How a dataset's postures were drawn: ``uniform`` (every sample kept), ``rejection``
    (uniform proposals kept while their bucket's quota is open, the authors' protocol)
    or ``perturbation`` (rejection, plus perturbations of boundary postures)."""
    return ("uniform" if config.uniform else
            "rejection" if config.balance == "none" else "perturbation")


def sampling_record(config) -> dict:
    """The sampling of a dataset for cards and metrics: ``{"sampling": ...}``, with
    ``at_limits`` (the share of proposal joints put at a limit) where it is not 0 and
    ``around`` (the anchors' digest, with their ``spread``) for a dataset drawn around
    anchors."""
    return {"sampling": sampling(config),
            **({"at_limits": config.at_limits} if config.at_limits else {}),
            **({"around": config.around, "spread": list(config.spread)}
               if config.around else {})}


def ground_truth(data, margin: float) -> dict:
    """The ground truth a model was trained on: collision geometry, the collided
    threshold of its labels and the sampling of its training data."""
    from ..dataset import DatasetConfig

    parts = data.manifest.get("parts")
    return {"geometry": data.config.geometry, "collided_below_m": margin,
            **sampling_record(data.config),
            **({"parts": [{"records": p["records"],
                           **sampling_record(DatasetConfig.from_dict(p["config"]))}
                          for p in parts]} if parts else {})}


def collided_labels(data, margin: float | None) -> tuple[np.ndarray, float]:
    """Labels ``distance < margin`` (default: the dataset's margin), refusing margins
    the stored distances cannot decide or that leave a class too small to learn."""
    margin = data.config.margin if margin is None else float(margin)
    collided = data.collided(margin)
    share = float(collided.mean())
    if not 0.05 <= share <= 0.95:
        raise ValueError(f"with a {margin} m margin {100 * share:.1f} % of the records are "
                         f"collided: the classes are too unbalanced to learn; generate a "
                         f"dataset with --margin {margin}")
    return collided, margin


def _train_kernel(method: str, x: np.ndarray, collided: np.ndarray, seed: int,
                  size: int, hyper: dict | None):
    from .kernel import fit_kernel, grid_search_svm

    rng = np.random.default_rng(seed)
    search = hyper or grid_search_svm(x, collided, seed=seed)
    sub = rng.permutation(len(x))[:size]
    model, info = fit_kernel(method, x[sub], collided[sub], search["C"], search["gamma"],
                             seed)
    train_acc = float(np.mean((model.gamma(x[sub]) < 0) == collided[sub]))
    info.update({"train_accuracy": train_acc, "train_samples": int(len(sub)),
                 "C": search["C"], "gamma": search["gamma"],
                 "grid_search": {k: v for k, v in search.items() if k != "grid"},
                 "method_note": "scikit-learn SVC, RBF kernel" if method == "svm" else
                 "budgeted RBF expansion (1000 free centres, hinge loss + L2, Adam): our "
                 "stand-in for CPSP/SVMperf, same functional form"})
    return model, info


def train_model(data_path: str | list[str], out: str | None = None, method: str = "nn",
                seed: int = 0, margin: float | None = None, config: TrainConfig | None = None,
                command: str | None = None, progress: bool = False,
                kernel_size: int = 20000, hyper: dict | None = None,
                submodel: int | None = None, point_pairs: list[str] | None = None,
                fresh: bool = False, checkpoint_minutes: float = CHECKPOINT_MINUTES):
    """Train the boundary model of the dataset's submodel and (with ``out``) save it.

    A network's training into ``out`` keeps a checkpoint there
    (``smNN.checkpoint.pt``, every ``checkpoint_minutes``): run the same command again
    after an interruption and it resumes; the file is removed once the model is saved.
    ``fresh`` discards a checkpoint found there first.

    Args:
        data_path: a dataset folder or packed file (:func:`sca_gym.dataset.load_dataset`),
            or a list of them, of one submodel, trained on together
            (:func:`sca_gym.dataset.load_datasets`).
        out: model folder; ``smNN.npz`` and ``smNN.json`` are written there.
        method: "nn" (the paper's network), "nn-points" (the network on joints and
            point distances, :mod:`sca_gym.learning.points_network`), "svm" or
            "sparse-svm" (kernel baselines, trained on ``kernel_size`` records; C and g
            from ``hyper`` or a grid search).
        margin: collided threshold in metres (default: the dataset's).
        command: the command line recorded in the model card.
        submodel: when given, the dataset must be of this submodel.
        point_pairs: for "nn-points", the distances by name, point pairs then segment
            pairs (:meth:`sca_gym.link_points.PointDistances.named`); default all 169
            point pairs.
    """
    from ..dataset import load_datasets
    from ..provenance import code_version
    from ..robot import ICub
    from .metrics import confusion
    from .model import BoundaryModel, make_card

    if method not in ("nn", "nn-points", "svm", "sparse-svm"):
        raise ValueError(f"unknown method {method!r}; use nn, nn-points, svm or sparse-svm")
    paths = [data_path] if isinstance(data_path, str) else list(data_path)
    data = load_datasets(paths)
    data_path = paths[0] if len(paths) == 1 else " + ".join(paths)
    if submodel is not None and data.config.submodel != submodel:
        raise ValueError(f"{data_path} holds a dataset of submodel {data.config.submodel}, "
                         f"not {submodel}")
    robot = ICub(data.config.robot)
    if data.manifest["robot"]["hash"] != robot.model_hash:
        raise ValueError(f"{data_path} was generated from other URDF/mesh files than the "
                         f"installed {robot.model_name}; regenerate it")
    collided, margin = collided_labels(data, margin)
    ckpt = None if out is None else checkpoint_path(out, data.config.submodel)
    if method in ("nn", "nn-points"):
        config = config or TrainConfig(seed=seed)
        features, wrap = data.features, None
        if method == "nn-points":
            from ..link_points import PointDistances
            from .points_network import PointsNetwork

            # the points sit on the collision shapes of the ground truth learned
            geometry = data.config.geometry
            named = None if point_pairs is None else PointDistances.named(
                robot, data.config.submodel, list(point_pairs), geometry)
            wrap, features = PointsNetwork.scaled_with_inputs(
                None, data.config.submodel, None if named is None else named.pairs,
                data.features, robot, None if named is None else named.segment_pairs,
                geometry)
        if ckpt is not None:
            if fresh:
                remove_checkpoints(restart_checkpoints(ckpt, config.restarts))
            os.makedirs(out, exist_ok=True)
        network, info = train_network(features, collided, config, progress=progress,
                                      checkpoint=ckpt, checkpoint_minutes=checkpoint_minutes)
        if wrap is not None:
            wrap.network = network
            network = wrap
        history = info.pop("history")
        info.update({"config": config.to_dict(), "final_val_loss": history[-1]["val_loss"],
                     "train_accuracy": confusion(collided, network.gamma(data.features))[
                         "accuracy"]})
    else:
        network, info = _train_kernel(method, data.features, collided, seed, kernel_size,
                                      hyper)
    card = make_card(robot, data.config.submodel, margin, data.config.near, method, network)
    card["ground_truth"] = ground_truth(data, margin)
    card["training"] = {"command": command, **info}
    card["dataset"] = _dataset_summary(paths, data)
    card["code_version"] = code_version()
    card["metrics"] = {}
    model = BoundaryModel(network, card)
    if out is not None:
        model.save(out)
        # the model is saved: the run is no longer to resume
        remove_checkpoints(restart_checkpoints(ckpt, config.restarts if config else 1))
    return model
