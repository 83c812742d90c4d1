"""Generating a dataset folder, in parallel, resumably.

:func:`generate_dataset` writes the manifest, then every chunk not yet on disk, on local
worker processes (each with its own FCL scene) or as Ray tasks, and finally the
summary. Rerun with the same configuration and folder, it verifies the chunks already
written, regenerates any that is corrupt (kept aside as ``*.corrupt``), and continues.
Rerun with only a larger ``size``, it grows the dataset: chunk ``i`` depends on the seed,
``i`` and its row count alone, so the smaller dataset's whole chunks are the larger one's
first chunks, kept as they are (the manifest lists what it grew from).

One generator at a time per folder: it holds an exclusive lock on ``<folder>/.lock``
(``flock``, released by the OS when the process dies), and a second one refuses to
start. Local workers watch their parent and exit when it is gone, so killing only the
``sca-gym dataset`` process leaves no worker behind.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context

import numpy as np

from ..labels import LABEL_NAMES
from ..mesh_checker import MeshChecker
from ..provenance import code_version
from ..robot import ICub
from ..submodels import submodel
from .anchors import folder_anchors
from .config import BUCKETS, DatasetConfig
from .load import load_records
from .store import (
    FORMAT,
    CorruptChunk,
    chunk_keys,
    chunk_path,
    read_chunk,
    read_manifest,
    write_chunk,
    write_manifest,
)

BACKENDS = ("local", "ray")
LOCK = ".lock"  #: the generator's lock file in a dataset folder
_CHECKERS: dict[tuple[str, str], MeshChecker] = {}  # one FCL scene per process, model
# and geometry


def _checker(model: str, geometry: str = "exact") -> MeshChecker:
    if (model, geometry) not in _CHECKERS:
        _CHECKERS[model, geometry] = MeshChecker(ICub(model), geometry=geometry)
    return _CHECKERS[model, geometry]


def make_chunk(config: dict, index: int, anchors: np.ndarray | None = None) -> dict:
    """Chunk ``index`` of the dataset ``config`` (a dict): the task every backend runs."""
    from .sampler import generate_chunk

    cfg = DatasetConfig.from_dict(config)
    return generate_chunk(cfg, index, _checker(cfg.robot, cfg.geometry), anchors)


def _manifest(config: DatasetConfig, robot: ICub, checker_pairs: list) -> dict:
    sm = submodel(config.submodel)
    return {
        "format": FORMAT,
        "status": "incomplete",
        "config": config.to_dict(),
        "config_key": config.key,
        "thresholds_m": {"collided": config.margin, "near": config.near},
        "robot": {"model": robot.model_name, "hash": robot.model_hash},
        "geometry": config.geometry,
        "code_version": code_version(),
        "joints": list(sm.joints),
        "held_posture": "zero (ICub.zero: 0 rad, elbows at their 15 deg lower limit)",
        "pairs": [list(p) for p in checker_pairs],
        "distance_note": f"exact below {config.near} m; values at or above it are lower "
                         f"bounds",
        "chunks": config.n_chunks,
    }


def _prepare(config: DatasetConfig, out: str, robot: ICub) -> dict:
    """Check the folder can hold this dataset; return its manifest (new or existing)."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"{out} exists and is not a folder")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the dataset folder {out}: {exc.strerror}") from exc
    if not os.access(out, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write to the dataset folder {out}; choose another --out")
    existing = read_manifest(out)
    if existing is None:
        if set(os.listdir(out)) - {LOCK}:
            raise ValueError(f"{out} is not empty and holds no dataset manifest; choose an "
                             f"empty or new folder (nothing was changed)")
        from ..collision_pairs import load_pairs

        manifest = _manifest(config, robot, list(load_pairs(robot)[config.submodel]))
        write_manifest(out, manifest)
        return manifest
    theirs = DatasetConfig.from_dict(existing["config"])
    diff = config.differences(theirs)
    if diff == [f"size: {theirs.size!r} != {config.size!r}"]:
        return _grow(config, theirs, out, existing, robot)
    if diff:
        raise ValueError(f"{out} holds a dataset with another configuration ("
                         + "; ".join(diff) + "); use another --out, or the same options "
                         "to resume it (nothing was changed)")
    if existing["robot"]["hash"] != robot.model_hash:
        raise ValueError(f"{out} was generated from other URDF/mesh files (hash "
                         f"{existing['robot']['hash'][:12]} != {robot.model_hash[:12]}); "
                         f"use another --out (nothing was changed)")
    return existing


def _grow(config: DatasetConfig, theirs: DatasetConfig, out: str, existing: dict,
          robot: ICub) -> dict:
    """The manifest of ``existing`` grown to ``config.size`` records (written at once;
    its chunks stay, and the new ones are generated after them)."""
    if existing["robot"]["hash"] != robot.model_hash:
        raise ValueError(f"{out} was generated from other URDF/mesh files; it cannot grow "
                         f"(use another --out; nothing was changed)")
    if config.size < theirs.size:
        raise ValueError(f"{out} holds {theirs.size} records: a dataset can grow but not "
                         f"shrink; use another --out (nothing was changed)")
    if theirs.size % theirs.chunk_size:
        raise ValueError(f"{out} ends with a partial chunk ({theirs.size} records, chunks of "
                         f"{theirs.chunk_size}), which a larger dataset draws differently; "
                         f"use another --out (nothing was changed)")
    grown = dict(existing)
    grown["grown_from"] = [*existing.get("grown_from", []),
                           {"size": theirs.size, "config_key": theirs.key,
                            "chunks": theirs.size // theirs.chunk_size,
                            "code_version": existing.get("code_version")}]
    grown.update({"status": "incomplete", "config": config.to_dict(),
                  "config_key": config.key, "chunks": config.n_chunks,
                  "code_version": code_version()})
    write_manifest(out, grown)
    return grown


def _scan(config: DatasetConfig, out: str, dim: int, manifest: dict,
          log: Callable[[str], None]) -> tuple[dict[int, dict], list[int]]:
    """Verified chunk stats on disk, and the indices still to generate."""
    for tmp in glob.glob(os.path.join(out, "chunks", "*.tmp")):
        os.remove(tmp)  # a temporary file of a killed run: never a complete chunk
    done, pending = {}, []
    for i in range(config.n_chunks):
        path = chunk_path(out, i)
        if not os.path.exists(path):
            pending.append(i)
            continue
        try:
            done[i] = read_chunk(out, config, i, dim, chunk_keys(config, manifest, i))["stats"]
        except CorruptChunk as exc:
            os.replace(path, path + ".corrupt")
            log(f"chunk {i} is corrupt and will be regenerated ({exc}); the bad file is "
                f"kept as {os.path.basename(path)}.corrupt")
            pending.append(i)
    return done, pending


@contextlib.contextmanager
def folder_lock(out: str) -> Iterator[None]:
    """Hold ``out``'s generator lock; ValueError when another process holds it."""
    try:
        os.makedirs(out, exist_ok=True)
        fd = os.open(os.path.join(out, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ValueError(f"cannot create the dataset folder {out}: {exc.strerror}") from exc
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise ValueError(f"another generator (pid {holder}) is writing {out}; wait for "
                             "it to finish, or use another --out (nothing was changed)"
                             ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def _watch_parent(parent: int) -> None:
    """Worker initializer: exit as soon as the generating process is gone (its pool
    would otherwise keep computing, a few hundred MB each, for good)."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="sca-gym-parent-watch").start()


def _run_local(config: DatasetConfig, pending: list[int], workers: int,
               anchors: np.ndarray | None):
    cfg = config.to_dict()
    if workers == 1:
        for i in pending:
            yield i, make_chunk(cfg, i, anchors)
        return
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                             initializer=_watch_parent, initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(make_chunk, cfg, i, anchors): i for i in pending}
        try:
            while futures:
                finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                for f in finished:
                    yield futures.pop(f), f.result()
        finally:
            for f in futures:
                f.cancel()


def _run_ray(config: DatasetConfig, pending: list[int], workers: int,
             address: str | None, anchors: np.ndarray | None):
    try:
        import ray
    except ImportError as exc:
        raise ValueError("the ray backend needs Ray: pip install 'sca-gym[cluster]'") from exc
    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": workers}
        ray.init(log_to_driver=False, **kwargs)
    try:
        task = ray.remote(num_cpus=1)(make_chunk)
        cfg, shared = ray.put(config.to_dict()), ray.put(anchors)
        refs = {task.remote(cfg, i, shared): i for i in pending}
        while refs:
            finished, _ = ray.wait(list(refs), num_returns=1)
            yield refs.pop(finished[0]), ray.get(finished[0])
    finally:
        if started:
            ray.shutdown()


def generate_dataset(config: DatasetConfig, out: str, workers: int = 1,
                     backend: str = "local", ray_address: str | None = None,
                     progress: bool = False, log: Callable[[str], None] = print,
                     anchors: np.ndarray | None = None) -> dict:
    """Generate (or resume) the dataset ``config`` in folder ``out``; returns the
    final manifest.

    Args:
        workers: local worker processes (``backend="local"``) or CPUs of a Ray instance
            started here (``backend="ray"`` without ``ray_address``).
        backend: "local" or "ray".
        ray_address: address of a running Ray cluster (e.g. ``"auto"``).
        progress: show a tqdm bar (samples/s, bucket fill, ETA).
        log: where reports go (corrupt chunks, shortfalls).
        anchors: for a dataset drawn around anchors (``config.around``), their features
            (n, dim) in [0, 1] (:func:`sca_gym.dataset.anchors.anchor_features`); needed
            for a new folder only, which keeps them.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {BACKENDS}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"{out} exists and is not a folder")
    with folder_lock(out):
        return _generate(config, out, workers, backend, ray_address, progress, log, anchors)


def _generate(config, out, workers, backend, ray_address, progress, log, anchors) -> dict:
    robot = ICub(config.robot)
    dim = submodel(config.submodel).dim
    if config.around is not None and anchors is None and read_manifest(out) is None:
        raise ValueError(f"a new dataset drawn around anchors needs them (digest "
                         f"{config.around}); pass the postures file with --around")
    manifest = _prepare(config, out, robot)
    anchors = folder_anchors(config, out, anchors)
    done, pending = _scan(config, out, dim, manifest, log)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.size, unit="sample", smoothing=0.05,
                   initial=sum(s["records"] for s in done.values()),
                   desc=f"submodel {config.submodel}")
        log = bar.write
    quota = np.array([config.quotas(config.chunk_rows(i)) for i in range(config.n_chunks)]
                     ).sum(axis=0)
    runner = (_run_local(config, pending, workers, anchors) if backend == "local"
              else _run_ray(config, pending, workers, ray_address, anchors))
    try:
        for i, records in runner:
            write_chunk(out, config, i, records)
            done[i] = records["stats"]
            if bar is not None:
                filled = np.sum([s["accepted"] for s in done.values()], axis=(0, 2))
                bar.set_postfix({b: f"{100 * f / max(q, 1):.0f}%" for b, f, q
                                 in zip(BUCKETS, filled, quota, strict=True) if q})
                bar.update(records["stats"]["records"])
    finally:
        if bar is not None:
            bar.close()
    manifest.update(summarize(config, out, done, manifest))
    manifest["status"] = "complete"
    write_manifest(out, manifest)
    short = manifest["shortfall"]
    if sum(short.values()):
        log(f"submodel {config.submodel}: buckets could not fill within the budget of "
            f"{config.budget} proposals per record: short by {short}")
    return manifest


def _ks_uniform(x: np.ndarray) -> np.ndarray:
    """Kolmogorov-Smirnov statistic of each column of ``x`` against U(0, 1)."""
    n = len(x)
    if n == 0:
        return np.zeros(x.shape[1])
    s = np.sort(x, axis=0)
    i = np.arange(1, n + 1)[:, None]
    return np.maximum((i / n - s).max(axis=0), (s - (i - 1) / n).max(axis=0))


def summarize(config: DatasetConfig, out: str, stats: dict[int, dict],
              manifest: dict | None = None) -> dict:
    """Counts per class and bucket, and how far the records depart from uniform."""
    data = load_records(out, config, manifest)
    n = len(data["label"])
    uniform_labels = np.sum([s["uniform_labels"] for s in stats.values()], axis=0)
    proposed = {k: int(sum(s["proposed"][k] for s in stats.values()))
                for k in ("uniform", "perturbed")}
    share = np.bincount(data["label"], minlength=3) / max(n, 1)
    rate = uniform_labels / max(uniform_labels.sum(), 1)
    shortfall = np.sum([s["shortfall"] for s in stats.values()], axis=0)
    ks = _ks_uniform(data["features"])
    return {
        "records": n,
        "counts": dict(zip(LABEL_NAMES, np.bincount(data["label"], minlength=3).tolist(),
                           strict=True)),
        "bucket_counts": dict(zip(BUCKETS, np.bincount(data["bucket"], minlength=3).tolist(),
                                  strict=True)),
        "shortfall": dict(zip(BUCKETS, shortfall.tolist(), strict=True)),
        "proposed": proposed,
        "generation_seconds": float(sum(s["seconds"] for s in stats.values())),
        "departure_from_uniform": {
            "uniform_label_rates": dict(zip(LABEL_NAMES, rate.round(5).tolist(), strict=True)),
            "dataset_label_shares": dict(zip(LABEL_NAMES, share.round(5).tolist(),
                                             strict=True)),
            "over_representation": {k: (round(float(s / r), 2) if r > 0 else None)
                                    for k, s, r in zip(LABEL_NAMES, share, rate, strict=True)},
            "perturbed_share": round(float(np.mean(data["source"] == 1)) if n else 0.0, 5),
            "feature_ks_vs_uniform": {"max": round(float(ks.max()), 4),
                                      "mean": round(float(ks.mean()), 4)},
        },
    }
