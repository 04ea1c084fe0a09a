"""Where every artefact lives: one place, used by the stages, the CLI and the tests.

``dvc.yaml`` repeats these paths as its deps and outs; ``tests/test_dvc_contract.py``
checks that the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROOT_MARKERS = ("dvc.yaml", "params.yaml")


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
