"""Figures of what Survive learned: danger maps, training curves and episode videos.

Needs matplotlib (``pip install 'survive[plots]'``); videos also need the env's renderer
(``pip install 'survive[video]'``). Every function imports matplotlib itself and draws with the Agg backend.
"""

from survive.plots.curves import plot_training_curves, read_progress
from survive.plots.dangermap import danger_pairs, danger_surfaces
from survive.plots.figure import save_figure
from survive.plots.grid import DangerGrid, danger_grid, grid_bounds, slice_state, visited_states
from survive.plots.state_info import KNOWN_ENVS, state_info, termination_bounds
from survive.plots.video import record_video

__all__ = [
    "KNOWN_ENVS",
    "DangerGrid",
    "danger_grid",
    "danger_pairs",
    "danger_surfaces",
    "grid_bounds",
    "plot_training_curves",
    "read_progress",
    "record_video",
    "save_figure",
    "slice_state",
    "state_info",
    "termination_bounds",
    "visited_states",
]
