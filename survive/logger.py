"""Episode records to CSV, and to TensorBoard when it is installed."""

from __future__ import annotations

import csv
import glob
from pathlib import Path
from typing import Any

from survive._format import csv_cell

EPISODE_FIELDS = (
    "timesteps",
    "episode",
    "length",
    "terminated",
    "failed",
    "failures",
    "epsilon",
    "transition_loss",
    "danger_loss",
    "wall_s",
    "reward_loss",
)
"""Columns of ``progress.csv``: one row per finished training episode (``reward_loss`` only for the
reward-aware objective, empty otherwise). A log that exists already is appended to in its own columns."""


class EpisodeLogger:
    """Appends one row per episode to ``log_dir/progress.csv`` and mirrors it as TensorBoard scalars.

    Args:
        log_dir: folder for the CSV and the TensorBoard events; None keeps records in memory only.

    ``tensorboard_dir``, when set (:meth:`tensorboard_to`), takes the TensorBoard events instead of ``log_dir``.
    """

    def __init__(self, log_dir: str | Path | None) -> None:
        self.records: list[dict[str, Any]] = []
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.tensorboard_dir: Path | None = self.log_dir
        self._writer: Any = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self.csv_path = self.log_dir / "progress.csv"
            self.columns: tuple[str, ...] = EPISODE_FIELDS
            if not self.csv_path.exists():
                with self.csv_path.open("w", newline="") as f:
                    csv.writer(f).writerow(EPISODE_FIELDS)
            else:  # appending: the file's own columns, so that a log written before a column was added stays whole
                with self.csv_path.open(newline="") as f:
                    self.columns = tuple(next(csv.reader(f), EPISODE_FIELDS))

    def tensorboard_to(self, folder: str | Path) -> None:
        """Write the TensorBoard events to ``folder``, made now, from now on (SB3's ``tensorboard_log`` run
        folders); asked for explicitly, TensorBoard must be installed (an ImportError says so, as SB3's)."""
        try:
            from torch.utils.tensorboard import SummaryWriter  # noqa: F401
        except ImportError as error:
            raise ImportError("tensorboard_log needs TensorBoard: pip install 'survive[tensorboard]'") from error
        self.flush()
        self.tensorboard_dir = Path(folder)
        self.tensorboard_dir.mkdir(parents=True, exist_ok=True)

    def _tensorboard(self) -> Any:
        """The TensorBoard writer, opened on first use (None when TensorBoard is not installed)."""
        if self._writer is None and self.tensorboard_dir is not None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # TensorBoard is optional; the CSV holds the same numbers
                return None
            self._writer = SummaryWriter(str(self.tensorboard_dir))
        return self._writer

    def record(self, tensorboard: bool = True, **row: Any) -> None:
        """One finished episode's row (:data:`EPISODE_FIELDS`): kept, written to the CSV, and with
        ``tensorboard`` to TensorBoard."""
        self.records.append(row)
        if self.log_dir is not None:
            with self.csv_path.open("a", newline="") as f:
                csv.writer(f).writerow([csv_cell(row.get(k)) for k in self.columns])
        writer = self._tensorboard() if tensorboard else None
        if writer is not None:
            step = row["timesteps"]
            writer.add_scalar("charts/episode_length", row["length"], step)
            writer.add_scalar("charts/failures", row["failures"], step)
            writer.add_scalar("charts/epsilon", row["epsilon"], step)
            for loss in ("transition_loss", "danger_loss", "reward_loss"):
                if row.get(loss) is not None:
                    writer.add_scalar(f"losses/{loss}", row[loss], step)

    def flush(self) -> None:
        """Write out and close the TensorBoard file (called by ``learn`` as it returns; a later record reopens it)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def tensorboard_run(tensorboard_log: str | Path, name: str, new_run: bool) -> Path:
    """SB3's run folder in ``tensorboard_log``: ``name_N``, N one more than the highest there (the highest
    itself unless ``new_run``, so that a continued ``learn`` goes on in the same folder; 1 in an empty one)."""
    numbers = [
        int(path.name[len(name) + 1 :])
        for path in Path(tensorboard_log).glob(f"{glob.escape(name)}_*")
        if path.name[len(name) + 1 :].isdigit()
    ]
    latest = max(numbers, default=0)
    return Path(tensorboard_log) / f"{name}_{latest + 1 if new_run or latest == 0 else latest}"
