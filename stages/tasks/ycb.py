"""YCB object assets: reading, validating and attaching them to a MuJoCo scene.

The factory reads the asset layout of ``assets/ycb/SOURCES.md``: one folder per object
holding ``meta.json`` (mass in kg, bounds, centroid and the oriented bounding box, all in
metres in the object's mesh frame) and its convex collision parts ``collision_NN.obj``.
The repository carries that subset (the collision parts and ``meta.json`` of every
object, 0.7 MB); the full folders with the textured visual meshes live in
``../shared/assets/ycb/`` and work as well, chosen by a task's ``assets_dir`` setting.
A relative ``assets_dir`` is resolved against the working directory, which is the
project root under ``dvc repro``; on a dask worker, against the working directory of the
process that submitted the shard (:func:`pipeline.paths.relative_base`). The folder's
``meta.json`` and collision parts travel with the shards (:func:`shipped_assets`,
:mod:`pipeline.shipping`), so a worker on another machine, with no copy of the assets,
reads the same bytes. Only the setting itself, as written, goes into the tables.

Mesh frame (``SOURCES.md`` section 2.4): the original YCB google_16k frame, z up, origin
near the bottom but not centred; to stand an object on a surface at height h put its
body at z = h - bounds_m[0][2].

Credit: YCB Object and Model Set (Calli et al. 2015), ycbbenchmarks.com, CC BY 4.0;
meshes modified (see assets/ycb/SOURCES.md).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.paths import relative_base
from pipeline.provenance import file_digest
from pipeline.shipping import ShippedFolder, localised

DEFAULT_ASSETS_DIR = "assets/ycb"
ASSET_FILES = ("*/meta.json", "*/collision_*.obj")  # what the tasks read of an object folder
ASSETS_DIR_DOC = "folder of YCB object folders (meta.json + collision_NN.obj); relative: to the project root"


@dataclass(frozen=True)
class YcbAsset:
    """One object's physical description, in its mesh frame (metres, kg).

    Attributes:
        name: folder name, e.g. ``006_mustard_bottle``.
        kind: ``box``, ``can``, ``bottle``, ``container`` ...
        mass_kg: the YCB mass; the collision parts share it by volume (uniform density).
        density_kg_m3: mass / total collision volume.
        bounds_m: (2, 3) axis-aligned bounds, min row then max row.
        centroid_m: (3,) centre of the scanned volume.
        parts: the convex collision parts, each ``(vertices (V, 3), faces (F, 3))``.
        box_half_extents_m, box_pos_m, box_quat_wxyz: the oriented bounding box of the
            scan (a MuJoCo ``box`` geom: size, pos, quat), for ideal flat faces.
    """

    name: str
    kind: str
    mass_kg: float
    density_kg_m3: float
    bounds_m: np.ndarray
    centroid_m: np.ndarray
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    box_half_extents_m: np.ndarray
    box_pos_m: np.ndarray
    box_quat_wxyz: np.ndarray

    @property
    def bottom_z_m(self) -> float:
        """Lowest point of the object in its mesh frame (stand it at h: body z = h - this)."""
        return float(self.bounds_m[0, 2])

    @property
    def radius_m(self) -> float:
        """Radius of a sphere about the mesh origin enclosing the object."""
        corners = np.array([[x, y, z] for x in self.bounds_m[:, 0] for y in self.bounds_m[:, 1] for z in self.bounds_m[:, 2]])
        return float(np.linalg.norm(corners, axis=1).max())


def assets_base() -> Path:
    """What a relative ``assets_dir`` is relative to: the submitting process's working directory."""
    return relative_base()


def resolve_assets_dir(setting: str | Path, root: Path | None = None) -> Path:
    """The assets folder of a setting, absolute; relative settings are taken from ``root``
    (default: :func:`assets_base`).

    Raises:
        InputError: The folder does not exist or is not a folder.
    """
    path = Path(setting)
    if not path.is_absolute():
        path = (root or assets_base()) / path
    path = localised(path)
    if not path.is_dir():
        raise InputError(f"assets_dir: expected a folder of YCB objects (see assets/ycb/SOURCES.md), "
                         f"{str(path)!r} {'is not a folder' if path.exists() else 'does not exist'}")
    return path.resolve()


def shipped_assets(params) -> tuple[ShippedFolder, ...]:
    """The asset folder of a task's params (its ``assets_dir``), as its shards read it: every
    object's ``meta.json`` and collision parts, not its visual meshes."""
    return (ShippedFolder(Path(params.assets_dir) if Path(params.assets_dir).is_absolute()
                          else assets_base() / params.assets_dir, ASSET_FILES),)


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a Wavefront OBJ collision part (no normals or UVs needed)."""
    import trimesh  # only when assets are first read

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types for unreadable files
        raise InputError(f"{path}: unreadable collision mesh ({error})") from error
    if len(mesh.faces) < 4:
        raise InputError(f"{path}: expected a closed convex collision part, got {len(mesh.faces)} faces")
    if not (mesh.is_watertight and mesh.is_convex):
        raise InputError(f"{path}: expected a watertight convex collision part (MuJoCo collides the convex hull, "
                         "so a non-convex part would collide as something else)")
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32)


@functools.lru_cache(maxsize=64)
def load_asset(assets_dir: str, name: str) -> YcbAsset:
    """Read and validate one object folder (cached per process).

    Raises:
        InputError: A missing or unreadable folder, ``meta.json`` or collision part, a
            mass that is not positive, or a collision part that is not convex.
    """
    folder = Path(assets_dir) / name
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        known = sorted(p.name for p in Path(assets_dir).iterdir() if (p / "meta.json").is_file()) if Path(assets_dir).is_dir() else []
        raise InputError(f"{meta_path}: missing; expected a YCB object folder {name!r} in {assets_dir}"
                         f"{' (found: ' + ', '.join(known) + ')' if known else ''}")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as error:
        raise InputError(f"{meta_path}: unreadable ({error})") from error
    mass = meta.get("mass_kg")
    if not isinstance(mass, (int, float)) or not mass > 0:
        raise InputError(f"{meta_path}: mass_kg: expected a positive mass in kg, got {mass!r}")
    files = sorted(folder.glob("collision_*.obj"))
    if not files:
        raise InputError(f"{folder}: expected collision parts collision_NN.obj, found none")
    parts = tuple(_read_obj(f) for f in files)
    volume = sum(_volume(v, f) for v, f in parts)
    box = meta.get("box_primitive") or {}
    bounds = np.asarray(meta["bounds_m"], dtype=float)
    return YcbAsset(
        name=name, kind=str(meta.get("kind", "")), mass_kg=float(mass), density_kg_m3=float(mass) / volume,
        bounds_m=bounds, centroid_m=np.asarray(meta.get("centroid_m", bounds.mean(axis=0)), dtype=float), parts=parts,
        box_half_extents_m=np.asarray(box.get("half_extents_m", (bounds[1] - bounds[0]) / 2), dtype=float),
        box_pos_m=np.asarray(box.get("pos_m", bounds.mean(axis=0)), dtype=float),
        box_quat_wxyz=np.asarray(box.get("quat_wxyz", (1.0, 0.0, 0.0, 0.0)), dtype=float),
    )


def _volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume of a closed triangle mesh (divergence theorem), m^3."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)


def add_mesh_body(spec: mujoco.MjSpec, parent: mujoco.MjsBody, asset: YcbAsset, body_name: str,
                  friction: float, free: bool = True, rgba=(0.8, 0.7, 0.2, 1.0)) -> mujoco.MjsBody:
    """A body ``body_name`` made of the asset's convex parts, geoms ``<body_name>/cNN``.

    The meshes are added to ``spec`` once per (asset, body) under ``<body_name>/cNN``; each
    geom takes the asset's density, so the body mass is the YCB mass. ``free`` adds a free
    joint. The body frame is the asset's mesh frame.
    """
    body = parent.add_body(name=body_name)
    if free:
        body.add_freejoint()
    for k, (vertices, faces) in enumerate(asset.parts):
        mesh_name = f"{body_name}/c{k:02d}"
        mesh = spec.add_mesh(name=mesh_name)
        mesh.uservert = vertices.ravel().tolist()
        mesh.userface = faces.ravel().tolist()
        body.add_geom(name=mesh_name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name,
                      density=asset.density_kg_m3, friction=[friction, 0.005, 0.0001], rgba=list(rgba))
    return body


def add_box_body(parent: mujoco.MjsBody, asset: YcbAsset, body_name: str, friction: float,
                 free: bool = True, rgba=(0.8, 0.7, 0.2, 1.0)) -> mujoco.MjsBody:
    """A body ``body_name`` with the asset's oriented bounding box as one geom ``<body_name>/box``.

    Flat faces for stacking (``SOURCES.md`` section 3). The body frame is the mesh frame;
    the box's density makes the body mass the YCB mass.
    """
    body = parent.add_body(name=body_name)
    if free:
        body.add_freejoint()
    half = asset.box_half_extents_m
    body.add_geom(name=f"{body_name}/box", type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(),
                  pos=asset.box_pos_m.tolist(), quat=asset.box_quat_wxyz.tolist(),
                  density=asset.mass_kg / float(np.prod(2 * half)), friction=[friction, 0.005, 0.0001], rgba=list(rgba))
    return body


def assets_digest(setting: str | Path | None) -> str | None:
    """sha256 of the files of an ``assets_dir`` setting's folder (None: no setting), for the keys
    of the shard store (:mod:`pipeline.shard_store`): new meshes make new shards."""
    return None if setting is None else file_digest(resolve_assets_dir(setting))
