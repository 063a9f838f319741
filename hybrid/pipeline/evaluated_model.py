"""A model of ``hybrid evaluate``: a checkpoint or a classical front end (``baseline:radar-icp``,
``baseline:kiss-icp``, ``baseline:correlation``: ``hybrid.front_ends``) run through the engine
as ``run-sequence`` runs it, or a reference (``baseline:mean-motion``: the training split's mean
relative pose with its spread as covariance; ``baseline:imu``: IMU dead reckoning); its relative
poses per sequence, cached while weights, settings and frames are the same; and the one graph
config every model of an evaluation shares."""
from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import logging
from pathlib import Path

import numpy as np

from hybrid.checkpoint import effective_config
from hybrid.config import Config, config_to_dict
from hybrid.data.sequence import BoreasSequence, find_sequences
from hybrid.engine.replay import replay_sequence
from hybrid.engine.sources import RelativePoses, load_relative_poses, save_relative_poses, source_id
from hybrid.errors import DataError
from hybrid.front_ends import REGISTRY, resolve_front_end
from hybrid.outdir import safe_name

log = logging.getLogger(__name__)

BASELINE_PREFIX = "baseline:"
# front ends by name (hybrid.front_ends.REGISTRY), and two references that are no front end
BASELINES = (*REGISTRY, "mean-motion", "imu")


def mean_motion(train_dir: Path, cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Mean and population std ``(6,)`` of the relative poses (network order) of every frame of
    the sequences in ``train_dir``."""
    from hybrid.data.frames import build_frames

    paths = find_sequences(train_dir) if train_dir.is_dir() else []
    if not paths:
        raise DataError(f"baseline:mean-motion: {train_dir} holds no sequences (the training split "
                        "of --data is needed for the mean motion)")
    targets = np.concatenate([[f.target for f in build_frames(BoreasSequence(p, cfg.data), cfg.data)]
                              for p in paths])
    return targets.mean(0), targets.std(0)


def shared_graph(models: list["EvaluatedModel"]):
    """One graph config for every model of an evaluation: the first network's (its checkpoint's
    recommended settings < ``--config`` < ``--set``), else the baselines' (packaged defaults <
    ``--config`` < ``--set``). A model whose own settings differ is told so on the log (one line
    naming the fields) and runs with the shared ones. Returns ``(graph, source)``."""
    first = next((m for m in models if m.model is not None), models[0])
    graph = first.cfg.graph
    for m in models:
        if m.cfg.graph != graph:
            diff = [f.name for f in dataclasses.fields(graph)
                    if getattr(graph, f.name) != getattr(m.cfg.graph, f.name)]
            log.warning("%s: its graph settings differ from %s's in %s; every model runs with "
                        "%s's (override with --config/--set)", m.spec, first.spec,
                        ", ".join(diff), first.spec)
            m.cfg = dataclasses.replace(m.cfg, graph=graph)
    return graph, first.spec


class EvaluatedModel:
    """A model to evaluate: a front end (a checkpoint, or a classical one by name, e.g.
    ``baseline:radar-icp``: :func:`hybrid.front_ends.resolve_front_end`), run through the
    engine as run-sequence runs it, or one of the references ``baseline:mean-motion`` /
    ``baseline:imu``."""

    def __init__(self, spec: str, overrides: tuple[str, ...], config_path, device,
                 train_dir: Path | None = None) -> None:
        self.spec = spec
        self.choice = None
        if spec.startswith(BASELINE_PREFIX):
            kind = spec[len(BASELINE_PREFIX):]
            if kind not in BASELINES:
                raise DataError(f"unknown baseline {spec!r}; known: "
                                + ", ".join(BASELINE_PREFIX + b for b in BASELINES))
            self.name, self.model = kind, None
            if kind in REGISTRY:
                self.choice = resolve_front_end(kind, device, overrides, config_path)
                self.cfg = self.choice.cfg
            else:
                self.cfg = effective_config(None, config_path, overrides)
            if kind == "mean-motion":
                if train_dir is None:
                    raise DataError("baseline:mean-motion needs the training split (train_dir)")
                self.motion = mean_motion(train_dir, self.cfg)
        else:
            self.choice = resolve_front_end(Path(spec), device, overrides, config_path)
            self.model, self.cfg, self.name = self.choice.model, self.choice.cfg, self.choice.name
        self.device = device
        self._source: str | None = None

    @property
    def cacheable(self) -> bool:
        """Whether the relative poses are worth caching (the front ends; not the references)."""
        return self.choice is not None

    def source(self) -> str:
        """Cache key: the network's weights and the settings that shape its input/output."""
        if self._source is None:
            cfg = config_to_dict(self.cfg)
            settings = {"model": self.spec if self.model is None else None, "data": cfg["data"],
                        "network": cfg["model"], "engine": "replay"}
            if self.model is None and self.name in REGISTRY:
                # a classical front end's code (its fixed sigmas included) shapes its outputs
                module = importlib.import_module(REGISTRY[self.name])
                settings["front_end"] = hashlib.sha256(inspect.getsource(module).encode()).hexdigest()
            self._source = source_id(settings, None if self.model is None
                                     else self.model.state_dict())
        return self._source

    def cached_relative_poses(self, seq: BoreasSequence, cache_dir: Path | None) -> RelativePoses:
        """:meth:`relative_poses`, read from / written to ``cache_dir/<model>/<sequence>.npz``."""
        if cache_dir is None or not self.cacheable:
            return self.relative_poses(seq)
        from hybrid.data.frames import build_frames

        seq_name = safe_name(seq.root.resolve().name, "sequence")  # "." or ".." must not climb
        path = Path(cache_dir) / safe_name(self.name, "model") / f"{seq_name}.npz"
        rel, why = load_relative_poses(path, build_frames(seq, self.cfg.data), self.source())
        if rel is not None:
            log.info("%s: %s relative poses from %s", seq.name, self.name, path)
            return rel
        if path.exists():
            log.info("%s: recomputing %s (%s)", seq.name, path, why)
        rel = self.relative_poses(seq)
        save_relative_poses(path, rel, self.source())
        return rel

    def measured(self) -> dict[str, bool]:
        """What the relative poses measure (:class:`RelativePoses` ``rotation_measured``,
        ``planar``): the front end's own statement; the mean motion is a full 6-DoF guess."""
        if self.choice is not None:
            return dict(self.choice.measures)
        return {"rotation_measured": True, "planar": False}

    def relative_poses(self, seq: BoreasSequence) -> RelativePoses:
        if self.name == "mean-motion" and self.model is None:
            from hybrid.data.frames import build_frames

            frames = build_frames(seq, self.cfg.data)
            mean, std = self.motion
            cov = np.broadcast_to(np.diag(np.maximum(std, 1e-6) ** 2), (len(frames), 6, 6)).copy()
            return RelativePoses(frames=frames, pose=np.tile(mean, (len(frames), 1)), cov=cov, masks={})
        # The engine (as run-sequence replays a drive); its ISAM2 trajectory is what
        # smooth(mode="incremental") recomputes from these measurements.
        return replay_sequence(seq, self.model, self.cfg, np.eye(4), device=self.device,
                               front_end=self.choice.make(seq.calib)).rel
