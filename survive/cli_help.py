"""How every ``survive`` command prints its ``--help`` (``survive.cli`` and ``survive.compare.cli`` share it)."""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults in the help, except where an option's help says its default in words already
    (``--env``'s "default: CartPole-v1; with --resume, the saved agent's"), which gets no second one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.help and "(default:" in action.help:
            return action.help
        return super()._get_help_string(action)
