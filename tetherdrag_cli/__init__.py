"""tetherdrag: validation and analysis of tether drag models for airborne wind energy.

The public API is importable from the package (``import tetherdrag_cli as td``); the names are
loaded on first use so that the command line starts quickly.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: The package version: the same as pyproject.toml's ``[project] version`` and the installed
#: distribution's (``tests/cli/test_package.py`` checks both). A constant, not
#: ``importlib.metadata.version``, whose import cost 30 ms of every command's start.
__version__ = "0.1.0"

_API = {
    "load_case": "io.case",
    "load_cases": "io.case",
    "Case": "io.case",
    "evaluate_case": "api",
    "evaluate_states": "physics.models",
    "Evaluation": "physics.models",
    "NodeForces": "physics.models",
    "SegmentStates": "physics.segment",
    "SegmentLoad": "physics.elements",
    "element_load": "physics.elements",
    "element_drag": "physics.elements",
    "drag_density": "physics.elements",
    "reference_load": "physics.reference",
    "SPLIT_RULES": "physics.split",
    "SplitEntry": "physics.split",
    "QUADRATURES": "physics.quadrature",
    "QuadratureEntry": "physics.quadrature",
    "QuadratureRule": "physics.quadrature",
    "ModelOptions": "physics.models",
    "Environment": "physics.environment",
    "UniformWind": "physics.environment",
    "PowerWind": "physics.environment",
    "LogWind": "physics.environment",
    "UniformAir": "physics.environment",
    "ConstantDragCoefficient": "physics.drag_coefficient",
    "IsaAir": "physics.environment",
    "TableWind": "physics.environment",
    "environment_warnings": "physics.environment",
    "AweboxPiecewise": "physics.drag_coefficient",
    "White": "physics.drag_coefficient",
    "TableCorrelation": "physics.drag_coefficient",
    "CORRELATIONS": "physics.drag_coefficient",
    "NoteLaw": "physics.laws",
    "CrossflowLaw": "physics.laws",
    "DRAG_LAWS": "physics.laws",
    "WIND_PROFILES": "physics.environment",
    "AIR_MODELS": "physics.environment",
    "CorrelationEntry": "physics.drag_coefficient",
    "Entry": "physics.registry",
    "Registry": "physics.registry",
    "quarter_estimate": "physics.models",
    "trivial_estimate": "physics.models",
    "evaluation_warnings": "api",
    "flexible_shape": "api",
    "solve_shapes": "physics.flexible",
    "FlexibleResult": "physics.flexible",
    "TetherSpec": "physics.tether",
    "InputError": "errors",
    "convergence_case": "studies.convergence",
    "convergence_study": "studies.convergence",
    "check_case": "studies.checks",
    "check_states": "studies.checks",
    "run_validation": "studies.validation",
    "write_junit": "io.junit",
    "read_awebox_csv": "io.awebox_csv",
    "analyse_trajectory": "studies.trajectory",
    "audit_trajectory": "studies.audit",
    "run_batch": "studies.batch",
    "options_for": "studies.batch",
    "write_example": "studies.batch",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    if name in _API:
        return getattr(import_module(f".{_API[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public API (for tab completion): what ``__all__`` lists."""
    return sorted(__all__)
