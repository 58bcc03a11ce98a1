"""vofdem: staged VOF-DEM analysis of submerged rubble mounds (OpenFOAM interFoam + LIGGGHTS).

The public API (see :mod:`orchestrator.api`)::

    from orchestrator import Case, Run

Names are imported on first use, so that the solver child processes (``python -m
orchestrator.dem.child``) do not load pandas, matplotlib or VTK with the package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["Case", "CaseError", "Cluster", "Run", "RunFolderError", "RunLayout", "SolverError", "load_case",
           "parse_case"]

_HOMES = {"Case": "case.config", "CaseError": "case.config", "Cluster": "pipeline.cluster", "load_case": "case.config",
          "parse_case": "case.config",
          "Run": "api", "RunFolderError": "runtime.runfolder", "RunLayout": "runtime.runfolder",
          "SolverError": "runtime.environment"}

if TYPE_CHECKING:
    from orchestrator.api import Run
    from orchestrator.case.config import Case, CaseError, load_case, parse_case
    from orchestrator.pipeline.cluster import Cluster
    from orchestrator.runtime.environment import SolverError
    from orchestrator.runtime.runfolder import RunFolderError, RunLayout


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
