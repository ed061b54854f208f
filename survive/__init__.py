"""survive: model-based reinforcement learning by modeling survival (Moazami & Doerschuk)."""

from survive.agent import Survive
from survive.callbacks import BaseCallback, CallbackList, EvalCallback
from survive.config import SurviveConfig
from survive.evaluation import evaluate

__version__ = "0.1.0"

__all__ = ["BaseCallback", "CallbackList", "EvalCallback", "Survive", "SurviveConfig", "__version__", "evaluate"]
