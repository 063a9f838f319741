"""Factor-graph settings (owned by graphs/; extended by the graph work)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GraphConfig:
    pass
