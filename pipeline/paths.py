"""Where every artefact lives: one place, used by the stages, the CLI and the tests.

The stage declarations (:mod:`pipeline.stage`) name their deps and outs through
:data:`TEMPLATE`, and ``dvc.yaml`` is generated from them, so the two always agree.

:func:`relative_base` is the folder that relative settings (a task's ``assets_dir``) are
taken from: the working directory of the process that submitted the running shard
(:func:`relative_to`; the runner ships it with every shard), so a worker of an external
cluster started in another working directory names the same folder as the submitting one,
and finds it in the copy shipped to it (:mod:`pipeline.shipping`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path

ROOT_MARKERS = ("dvc.yaml", "params.yaml")
BANDIT_DIR = Path("datasets") / "bandit"  # stage bandit's outputs, under the project root (it takes no task)


_RELATIVE_BASE: ContextVar[Path | None] = ContextVar("relative_base", default=None)


def relative_base() -> Path:
    """The folder relative settings are taken from: the submitting process's working directory
    while a shard of it runs (:func:`relative_to`), else this process's."""
    return _RELATIVE_BASE.get() or Path.cwd()


@contextlib.contextmanager
def relative_to(folder: Path | str) -> Iterator[Path]:
    """Run the block with relative settings taken from ``folder`` (see :func:`relative_base`)."""
    resolved = Path(folder).resolve()
    token = _RELATIVE_BASE.set(resolved)
    try:
        yield resolved
    finally:
        _RELATIVE_BASE.reset(token)


def find_root(start: Path | None = None) -> Path:
    """The nearest folder at or above ``start`` (default: cwd) holding dvc.yaml or params.yaml."""
    here = Path(start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if any((folder / marker).exists() for marker in ROOT_MARKERS):
            return folder
    return here


@dataclass(frozen=True)
class TaskPaths:
    """Artefact paths of one task under a project root."""

    root: Path
    task: str

    @property
    def dataset(self) -> Path:
        return self.root / "datasets" / self.task

    @property
    def episodes_dir(self) -> Path:
        return self.dataset / "episodes"

    @property
    def episodes_table(self) -> Path:
        return self.episodes_dir / "episodes.parquet"

    @property
    def objects_table(self) -> Path:
        return self.episodes_dir / "objects.parquet"

    @property
    def features(self) -> Path:
        return self.dataset / "features.parquet"

    @property
    def modes_dir(self) -> Path:
        return self.dataset / "modes"

    @property
    def actions_dir(self) -> Path:
        """Corrective actions tried per mode: ``trials.parquet`` and ``summary.json``."""
        return self.dataset / "actions"

    @property
    def actions_plot(self) -> Path:
        """The DVC plot of stage ``actions``: P(success) per mode and primitive, with its interval."""
        return self.dataset / "actions.csv"

    @property
    def enriched_dir(self) -> Path:
        """Stage ``enrich``'s extra episodes (the task's tables and MCAP shards), their features,
        modes, proposal weights and ``summary.json``."""
        return self.dataset / "enriched"

    def episode_files(self, name: str) -> list[Path]:
        """The simulation table ``name`` (``episodes.parquet`` or ``objects.parquet``) of the
        nominal episodes, then of stage ``enrich``'s extra ones where it has written any."""
        extra = self.enriched_dir / name
        return [self.episodes_dir / name, *([extra] if extra.exists() else [])]

    @property
    def depth_dir(self) -> Path:
        """Depth frames: ``frames-NNNNN.parquet`` and ``.mcap`` per shard."""
        return self.dataset / "depth"

    @property
    def preprocessed_dir(self) -> Path:
        """Network inputs and targets: ``shard-NNNNN.parquet`` and ``classes.parquet``."""
        return self.dataset / "preprocessed"

    @property
    def depth_robust_dir(self) -> Path:
        """The validation episodes' depth frames from other views with other noise."""
        return self.dataset / "depth_robust"

    @property
    def preprocessed_robust_dir(self) -> Path:
        """The network inputs of :attr:`depth_robust_dir`: the second synthetic test set."""
        return self.dataset / "preprocessed_robust"

    @property
    def suite_depth_dir(self) -> Path:
        """The robustness suite's depth frames: ``<family>/frames-NNNNN.parquet`` per shift family."""
        return self.dataset / "suite" / "depth"

    @property
    def suite_preprocessed_dir(self) -> Path:
        """The robustness suite's network inputs: one preprocessed folder per shift family."""
        return self.dataset / "suite" / "preprocessed"

    @property
    def stiction_table(self) -> Path:
        """A pile task's extraction effort of every object (stage ``stiction``)."""
        return self.dataset / "stiction.parquet"

    @property
    def perception_table(self) -> Path:
        """The same labels from a noisy depth image (stage ``pile_perception``)."""
        return self.dataset / "perception.parquet"

    @property
    def plots_dir(self) -> Path:
        """A pile task's stiction plots (stage ``stiction_plots``)."""
        return self.dataset / "plots"

    @property
    def labels(self) -> Path:
        return self.root / "labels" / f"{self.task}.yaml"

    @property
    def models_dir(self) -> Path:
        return self.root / "models" / self.task

    def variant_dir(self, variant: str) -> Path:
        """Where the model variant ``variant`` of this task lives (``train.variants``)."""
        return self.models_dir / "variants" / variant

    def ensemble_dir(self, ensemble: str) -> Path:
        """Where the ensemble ``ensemble`` of this task's models lives (``train.ensembles``)."""
        return self.models_dir / "ensembles" / ensemble

    def shard(self, index: int) -> Path:
        return self.episodes_dir / f"shard-{index:05d}.mcap"


TEMPLATE = TaskPaths(Path(), "{task}")
"""The artefact paths as templates relative to the project root, ``{task}`` for the task name
(what :class:`pipeline.stage.DvcStage` declares and ``dvc.yaml`` repeats)."""
