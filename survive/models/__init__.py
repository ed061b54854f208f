"""The learned models: per-action transition models, the danger map, and the reward-aware objective's reward model."""

from survive.models.danger import DangerModel
from survive.models.normalizer import Normalizer
from survive.models.reward import RewardModel
from survive.models.stacked import StackedMLP
from survive.models.transition import ConditionedTransitionModel, PerActionTransitionModel, TransitionModel

__all__ = [
    "ConditionedTransitionModel",
    "DangerModel",
    "Normalizer",
    "PerActionTransitionModel",
    "RewardModel",
    "StackedMLP",
    "TransitionModel",
]
