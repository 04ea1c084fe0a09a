"""Parameters of the pile stages: the ``stiction``, ``pile_perception`` and ``stiction_plots`` sections."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from pipeline.params import FloatRange, Section
from stages.tasks.piles.pull import PullParams
from stages.tasks.piles.wrist import WristParams


class GpisParams(Section):
    """``stiction.gpis``: the implicit surface fit (:meth:`stages.stiction.gpis.GPIS.fit`).

    Why smoother than the fit's own defaults (0.5, 0.01): perturbed samples scatter about
    the manifold, and a surface that follows the scatter puts its closest point at the
    luckiest draw, below the unperturbed manifold. Noise 0.2 and length 1.2 fit the mean
    (the figures: docs/performance.md, "Measured choices").
    """

    length_scale: float = Field(1.2, gt=0.0, le=10.0, description="RBF length, units of the median sample distance")
    noise: float = Field(0.2, gt=0.0, le=1.0, description="variance of the potential at the samples")
    offset: float = Field(0.5, gt=0.0, le=5.0, description="distance of the +-1 training points")
    optimize: bool = False
    refine: Literal["local", "nelder-mead", "none"] = "local"  # see closest_point


class GraspParams(Section):
    """``stiction.grasp``: the system's grasp wrench limits W_g^c (SPEC B)."""

    max_force_n: float = Field(150.0, gt=0.0, le=1e6, description="largest force at the grasp (N)")
    max_torque_nm: float = Field(15.0, gt=0.0, le=1e6, description="largest torque at the grasp (N m)")


class StictionParams(Section):
    """``stiction`` in ``params.yaml``."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="pile e perturbs from (seed, '<task>.stiction', e)")
    shard_piles: int = Field(10, ge=1, le=100_000, description="piles per dask task (changes no table byte)")
    directions: int = Field(32, ge=8, le=4096, description="Fibonacci extraction directions")
    repeats: int = Field(1, ge=1, le=100, description="perturbed samples per direction")
    sigma_mass: float = Field(0.1, ge=0.0, le=1.0, description="relative std of every mass and load")
    sigma_mu: float = Field(0.05, ge=0.0, le=1.0, description="std of every friction coefficient")
    sigma_angle_rad: float = Field(0.05, ge=0.0, le=1.0, description="std of every contact normal's tilt (rad)")
    sharing: Literal["lever", "equal", "full"] = "lever"
    side_tolerance: float = Field(0.05, ge=0.0, le=1.0, description="|n_z| below which a contact is a side contact")
    near_contact_m: float = Field(0.01, ge=0.0, le=0.1, description="non-touching pairs this close are edges too (m)")
    bound_sigmas: float = Field(2.0, ge=0.0, le=10.0, description="bound = magnitude + this many std")
    gpis: GpisParams = GpisParams()
    grasp: GraspParams = GraspParams()
    pull: PullParams = PullParams()
    wrist: WristParams = WristParams()


class PilePerceptionParams(Section):
    """``pile_perception`` in ``params.yaml`` (m, degrees, kg/m^3)."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="pile e draws camera and noise from (seed, '<task>.perception', e)")
    shard_piles: int = Field(10, ge=1, le=100_000, description="piles per dask task (changes no table byte)")
    width_px: int = Field(320, ge=32, le=4096, description="image width; the focal length scales with it (Kinect FOV)")
    height_px: int = Field(240, ge=24, le=4096, description="image height")
    distance_m: FloatRange(0.3, 20.0) = (1.3, 1.8)
    elevation_deg: FloatRange(5.0, 90.0) = (50.0, 80.0)
    azimuth_deg: FloatRange(-360.0, 360.0) = (-180.0, 180.0)
    plane_threshold_m: float = Field(0.015, gt=0.0, le=0.5, description="points this close to the plane are ground")
    voxel_m: float = Field(0.012, gt=0.0, le=0.5, description="voxel grid of the singulation")
    cluster_eps_m: float = Field(0.03, gt=0.0, le=1.0, description="DBSCAN neighbourhood radius")
    min_points: int = Field(60, ge=4, le=100_000, description="voxels a candidate needs")
    concave_tolerance: float = Field(0.15, ge=0.0, le=2.0, description="(n_i - n_j) . d below -this is a concave crease")
    density_kg_m3: float = Field(600.0, gt=0.0, le=1e5, description="assumed density: mass = hull volume x this")
    assumed_mu: float = Field(0.5, ge=0.0, le=5.0, description="friction coefficient assumed at every contact")
    adjacency_m: float = Field(0.03, gt=0.0, le=1.0, description="candidates this close touch")
    ground_contact_m: float = Field(0.03, ge=0.0, le=1.0, description="a candidate this close to the plane stands on it")
    sigma_mass: float = Field(0.3, ge=0.0, le=1.0, description="relative std of estimated masses")
    sigma_mu: float = Field(0.15, ge=0.0, le=1.0, description="std of the assumed friction")
    sigma_angle_rad: float = Field(0.15, ge=0.0, le=1.0, description="std of the assumed (vertical) normals' tilt")


class StictionPlotsParams(Section):
    """``stiction_plots`` in ``params.yaml``."""

    episode: int = Field(-1, ge=-1, description="pile whose manifold is drawn (-1: see the module docstring)")
    object: int = Field(-1, ge=-1, description="object of that pile (-1: the one with the most loads)")
    directions: int = Field(400, ge=8, le=20_000, description="Fibonacci directions of the drawn manifold")
    cap_factor: float = Field(3.0, gt=1.0, le=100.0, description="never-moving directions drawn at this x median")
