"""Front ends by name: what ``--front-end`` and ``hybrid evaluate``'s ``baseline:`` models run.

A front end (:class:`hybrid.engine.front_end.FrontEnd`) turns each radar frame's messages into
a relative pose with a 6x6 covariance and says what it measured; one file each:
``raci_net.py`` (a checkpoint), ``radar_icp.py``, ``kiss_icp.py`` (``kiss`` extra),
``correlation.py``. A new one is a new file with ``NAME``, ``MEASURES`` and ``make(cfg, calib)``
(optionally ``check(cfg)``, run before any work) and one line in :data:`REGISTRY`.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

# name -> module implementing it (imported only when used: kiss-icp is an optional extra)
REGISTRY = {"radar-icp": "hybrid.front_ends.radar_icp", "kiss-icp": "hybrid.front_ends.kiss_icp",
            "correlation": "hybrid.front_ends.correlation"}


@dataclass
class FrontEndChoice:
    """A resolved ``--front-end``: its name, the effective config it runs with, the network
    (None for a classical front end) and how to make a fresh front end for one drive.

    Attributes:
        name: ``radar-icp``, ``kiss-icp``, ``correlation``, or the checkpoint's name.
        spec: what was asked for (a name or a checkpoint path).
        cfg: the effective :class:`hybrid.config.Config` (a checkpoint's, else the defaults <
            ``--config`` < ``--set``).
        measures: ``{"rotation_measured", "planar"}`` of its relative poses.
        model: the network, or None.
        checkpoint: the checkpoint path, or None.
        make: ``make(calib) -> FrontEnd``.
    """

    name: str
    spec: str
    cfg: Any
    measures: dict[str, bool]
    model: Optional[Any]
    checkpoint: Optional[Path]
    make: Callable[[Any], Any]


def known() -> str:
    return ", ".join(REGISTRY) + ", or a checkpoint file"


def resolve_front_end(spec: str | Path, device: Any = "cpu", overrides: tuple[str, ...] = (),
                      config_path: str | Path | None = None) -> FrontEndChoice:
    """The front end ``spec`` names (a :data:`REGISTRY` name, else a checkpoint path).

    Raises:
        ConfigError: a classical front end's missing extra, bad settings.
        CheckpointError: an unknown name that is no checkpoint file either.
    """
    from hybrid.checkpoint import effective_config
    from hybrid.errors import CheckpointError

    text = str(spec)
    if text in REGISTRY:
        module = importlib.import_module(REGISTRY[text])
        cfg = effective_config(None, config_path, overrides)
        if hasattr(module, "check"):
            module.check(cfg)
        return FrontEndChoice(text, text, cfg, dict(module.MEASURES), None, None,
                              lambda calib: module.make(cfg, calib))
    path = Path(spec)
    if not path.is_file():
        if path.suffix or len(path.parts) > 1:  # meant as a file
            raise CheckpointError(f"checkpoint not found: {path} (front ends by name: "
                                  f"{', '.join(REGISTRY)})")
        raise CheckpointError(f"front end {text!r}: no such name and no checkpoint file; known: "
                              + known())
    from hybrid.bridge import network_measures
    from hybrid.front_ends import raci_net

    model, cfg = raci_net.load(path, device, overrides, config_path)
    name = raci_net.name_of(path)
    return FrontEndChoice(name, text, cfg, network_measures(cfg.model), model, path,
                          lambda calib: raci_net.make(model, cfg, calib, device, name))
