"""Optional extras (``pip install 'raci-hybrid[NAME]'``): import one on first use, or say in one
line how to install it. The core commands never import them."""
from __future__ import annotations

import importlib
from types import ModuleType

from hybrid.errors import ConfigError


def require_extra(modules: str | tuple[str, ...], feature: str, extra: str, package: str
                  ) -> ModuleType:
    """Import ``modules`` (the first is returned) for ``feature`` of the ``extra`` extra.

    Raises:
        ConfigError: one of them cannot be imported; the message names ``package`` and the
            install command.
    """
    names = (modules,) if isinstance(modules, str) else modules
    try:
        loaded = [importlib.import_module(name) for name in names]
    except ImportError as err:
        raise ConfigError(f"{feature} needs the {package} package ({err}); install it with: "
                          f"pip install 'raci-hybrid[{extra}]' (or pip install {package})") from err
    return loaded[0]
