"""The learned models: per-action transition models and the danger map."""

from survive.models.danger import DangerModel
from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP
from survive.models.transition import ConditionedTransitionModel, TransitionModel

__all__ = ["ConditionedTransitionModel", "DangerModel", "Normalizer", "StackedMLP", "TransitionModel"]
