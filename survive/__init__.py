"""survive: model-based reinforcement learning by modeling survival (Moazami & Doerschuk).

The public names are imported on first use (PEP 562), so ``survive --help`` and ``survive.config`` do not
pay for importing PyTorch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from survive.agent import Survive
    from survive.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
    from survive.config import SurviveConfig
    from survive.evaluation import evaluate
    from survive.shield import DangerShield, ShieldedPolicy, SurviveShield
    from survive.vec_shield import VecSurviveShield

from survive.version import installed_version

__version__ = installed_version()

_WHERE = {
    "Survive": "survive.agent",
    "BaseCallback": "survive.callbacks",
    "CallbackList": "survive.callbacks",
    "CheckpointCallback": "survive.callbacks",
    "EvalCallback": "survive.callbacks",
    "SurviveConfig": "survive.config",
    "evaluate": "survive.evaluation",
    "DangerShield": "survive.shield",
    "ShieldedPolicy": "survive.shield",
    "SurviveShield": "survive.shield",
    "VecSurviveShield": "survive.vec_shield",  # needs stable-baselines3 (the bench extra)
}

__all__ = [
    "BaseCallback",
    "CallbackList",
    "CheckpointCallback",
    "DangerShield",
    "EvalCallback",
    "ShieldedPolicy",
    "Survive",
    "SurviveConfig",
    "SurviveShield",
    "VecSurviveShield",
    "__version__",
    "evaluate",
]


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'survive' has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
