"""The clutter placement task's parameters and scenes (SPEC A2): what is sampled per
episode (:mod:`stages.tasks.clutter.task` describes the order and simulates it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field, field_validator, model_validator

from pipeline.params import FloatRange, IntRange
from stages.tasks import ycb
from stages.tasks.container import Container, NominalContainer, sample_container
from stages.tasks.physics import SLEEP_TOLERANCE_DOC
from stages.tasks.settings import PlacementTaskParams, PreprocessSettings, RenderSettings, TrainSettings

# The default clutter: the boxes, cans, bowl and mug of the set, less the two flat boxes
# (008_pudding_box, 009_gelatin_box: 3-4 cm thick), which build little height in the bin
# and so rarely hold the bottle above the rim; they can be added in params.yaml.
DEFAULT_CLUTTER = ("003_cracker_box", "004_sugar_box", "005_tomato_soup_can", "010_potted_meat_can", "024_bowl",
                   "025_mug", "036_wood_block", "061_foam_brick")
# The bin_open_box of assets/ycb (SOURCES.md section 3): a Container, scaled per episode.
YCB_BIN = NominalContainer(inner_x_m=0.38, inner_y_m=0.28, height_m=0.14, wall_m=0.01)




def _folder_name(name: str) -> str:
    """``name`` if it is a plain folder name inside ``assets_dir`` (not a path)."""
    if not name or name in (".", "..") or "/" in name or "\\" in name:
        raise ValueError(f"expected a YCB object folder name such as '006_mustard_bottle', got {name!r}")
    return name


class ClutterPlacementParams(PlacementTaskParams):
    """``tasks.clutter_placement`` in ``params.yaml`` (metres, radians).

    The smaller bin is seen closer and from above, into it past the clutter; its images
    and model add the height ``change`` since the frame before the release and the
    ``container_distance`` to the bin's inner box.
    """

    episodes: int = Field(5_000, ge=1, le=10_000_000, description="episodes to simulate")
    assets_dir: str = Field(ycb.DEFAULT_ASSETS_DIR, min_length=1, description=ycb.ASSETS_DIR_DOC)
    manipuland: str = Field("006_mustard_bottle", min_length=1, description="YCB object placed into the bin")
    clutter_assets: tuple[str, ...] = Field(
        DEFAULT_CLUTTER, min_length=1, description="YCB objects the clutter is drawn from, without replacement"
    )
    nominal_container: NominalContainer = YCB_BIN
    container_scale: FloatRange(1e-3, 100.0) = (0.7, 1.3)  # per-axis scale factor range
    ground_half_extent_m: float = Field(2.0, ge=0.0, le=100.0, description="bin x, y ~ U[-e, e]")
    n_clutter: IntRange(0, 32) = (2, 5)
    clutter_offset_widths: float = Field(0.1, ge=0.0, le=100.0, description="clutter offset ~ U[-c W, c W]^2 with this c")
    clutter_release_clearance_m: float = Field(0.01, ge=0.0, le=10.0, description="clutter bounding sphere gap above the rim")
    clutter_settle_s: float = Field(1.5, gt=0.0, le=60.0, description="longest clutter settle before the release (s)")
    drop_offset_widths: float = Field(0.4, ge=0.0, le=100.0, description="bottle offset ~ U[-k W, k W]^2 with this k")
    orientation_rad: FloatRange(-2 * math.pi, 2 * math.pi) = (0.0, math.pi)
    release_clearance_m: float = Field(0.02, ge=0.0, le=10.0, description="bottle bounding sphere gap above rim and clutter")
    # Box-box and box-hull contacts cost less than hull-hull ones and rest sooner on flat
    # faces (docs/performance.md). The oriented boxes lie within 1-8 mm of the scans.
    box_primitives: bool = Field(True, description="clutter of kind 'box' collides as its oriented bounding box")
    # On by default: settled clutter costs nothing while the bottle falls (stages.tasks.physics,
    # "island sleeping"). 0.01 m/s is half the rest speed; 0 gives the dataset of earlier runs.
    sleep_tolerance_m_s: float = Field(0.01, ge=0.0, le=0.1, description=SLEEP_TOLERANCE_DOC)
    render: RenderSettings = RenderSettings(viewpoint={"distance_m": (0.7, 1.0), "elevation_deg": (60.0, 88.0)})
    preprocess: PreprocessSettings = PreprocessSettings(channels=("gx", "gy", "magnitude", "change", "container_distance"))
    train: TrainSettings = TrainSettings(model="cnn_small", channels=("gx", "gy", "magnitude", "change", "container_distance"), epochs=30)

    @field_validator("clutter_assets")
    @classmethod
    def _distinct(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        repeated = sorted({name for name in value if value.count(name) > 1})
        if repeated:
            raise ValueError(f"expected distinct YCB object folders, repeated {repeated}")
        return tuple(_folder_name(name) for name in value)

    @field_validator("manipuland")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        return _folder_name(value)

    @model_validator(mode="after")
    def _enough_clutter(self) -> ClutterPlacementParams:
        if self.manipuland in self.clutter_assets:
            raise ValueError(f"manipuland {self.manipuland!r} is also in clutter_assets; the set holds one of each")
        if self.n_clutter[1] > len(self.clutter_assets):
            raise ValueError(f"n_clutter max {self.n_clutter[1]} is above the {len(self.clutter_assets)} clutter_assets "
                             "(clutter is drawn without replacement)")
        return self


# --- sampling ------------------------------------------------------------------------


@dataclass(frozen=True)
class ClutterScene:
    """One sampled episode before release (metres, radians, world axes).

    ``clutter`` indexes ``clutter_assets``, in object order (object ``i + 1``).
    ``offsets`` (n + 1, 2) are centroid offsets from the bin centre and ``euler``
    (n + 1, 3) extrinsic x-y-z release angles, the manipuland first.
    """

    container: Container
    scale: np.ndarray
    clutter: tuple[int, ...]
    offsets: np.ndarray
    euler: np.ndarray


def sample_scene(p: ClutterPlacementParams, rng: np.random.Generator) -> ClutterScene:
    """Draw one scene from ``rng`` in a fixed order (module docstring)."""
    container, scale = sample_container(p, rng)  # the bin exactly as SPEC A1's container
    n = int(rng.integers(p.n_clutter[0], p.n_clutter[1] + 1))
    clutter = tuple(int(i) for i in rng.choice(len(p.clutter_assets), size=n, replace=False))
    w = p.nominal_container.inner_x_m
    clutter_offsets = rng.uniform(-p.clutter_offset_widths * w, p.clutter_offset_widths * w, size=(n, 2))
    clutter_euler = rng.uniform(*p.orientation_rad, size=(n, 3))
    offset = rng.uniform(-p.drop_offset_widths * w, p.drop_offset_widths * w, size=(1, 2))
    euler = rng.uniform(*p.orientation_rad, size=(1, 3))
    return ClutterScene(container, scale, clutter, np.concatenate([offset, clutter_offsets]),
                        np.concatenate([euler, clutter_euler]))
