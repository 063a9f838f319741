"""Where the shipped YAML configs live, in a checkout and in an installed wheel.

A checkout has them in the top-level ``configs/`` folder; a wheel carries the same files as the
package data ``hybrid/configs/`` (``pyproject.toml`` maps one onto the other). A config argument
that is not an existing file is looked up there, so ``--config configs/paper.yaml``,
``--config paper`` and ``--recipe configs/sim/tiny.yaml`` work from any folder.
"""
from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent
_CHECKOUT_CONFIGS = _PACKAGE_DIR.parent / "configs"
_WHEEL_CONFIGS = _PACKAGE_DIR / "configs"

CONFIG_DIR = _CHECKOUT_CONFIGS if (_CHECKOUT_CONFIGS / "default.yaml").is_file() else _WHEEL_CONFIGS
DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


def resolve_config_file(path: str | Path, under: str = "") -> Path:
    """``path`` if it is a file, else the shipped config it names; unchanged if neither exists.

    Names are tried relative to the shipped folder with a leading ``configs/`` removed and with
    ``.yaml`` added when missing: ``paper``, ``paper.yaml``, ``configs/paper.yaml`` and
    ``sim/tiny`` all resolve; with ``under="sim"`` (recipes) also ``tiny``. A missing file is left for the reader to report by its given name.
    """
    given = Path(path)
    if given.is_file() or given.is_absolute():
        return given
    parts = given.parts[1:] if given.parts[:1] == ("configs",) else given.parts
    if not parts:
        return given
    rel = Path(*parts)
    folders = (CONFIG_DIR, CONFIG_DIR / under) if under else (CONFIG_DIR,)
    for candidate in (d / r for d in folders for r in (rel, rel.with_name(rel.name + ".yaml"))):
        if candidate.is_file():
            return candidate
    return given
