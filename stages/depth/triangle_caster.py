"""Ray casting of a MuJoCo scene's boxes and meshes as triangles, through Embree.

Open3D's ``RaycastingScene`` wraps Intel Embree, a bounding-volume hierarchy over the
triangles with SIMD ray packets. On the YCB clutter scenes (28 mesh geoms, 5,600
triangles) it casts a frame's rays faster than ``mujoco.mj_multiRay``, which tests every
geom's bounding sphere per ray before walking a mesh's own tree (the times:
docs/performance.md, "Ray casting").

A box is exactly its 12 triangles and a MuJoCo mesh geom *is* its triangles (``mj_ray``
intersects the faces of ``model.mesh_face``, not the convex hull the collisions use), so
for scenes of planes, boxes and meshes the hits are MuJoCo's: the same geom at every
pixel and depths within a few micrometres (Embree computes in float32; the vertices are
moved into the camera frame first, so they are at most a few metres from the origin and
keep sub-micrometre precision). Planes are left out here and intersected in closed form
by :mod:`stages.depth.raycast`. Scenes with curved primitives (spheres, capsules,
cylinders, ellipsoids) are not triangulated: :func:`triangle_caster` returns None and the
caller uses ``mj_multiRay``.

Geoms that ``mj_ray`` skips are skipped here too: those made invisible by an alpha of 0
in their own or their material's colour.

Frames: the scene is built in the camera frame of ``pose`` (x right, y down, z forward,
metres), so a ray ``(x, y, 1)`` from the origin meets a surface at the depth z ``t``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from stages.depth.viewpoint import CameraPose

_BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
# Two triangles per face, listed face by face: triangle t lies on face t // 2.
_BOX_TRIANGLES = np.array([
    [0, 1, 3], [0, 3, 2],  # x = -1
    [4, 6, 7], [4, 7, 5],  # x = +1
    [0, 4, 5], [0, 5, 1],  # y = -1
    [2, 3, 7], [2, 7, 6],  # y = +1
    [0, 2, 6], [0, 6, 4],  # z = -1
    [1, 5, 7], [1, 7, 3],  # z = +1
], dtype=np.uint32)
_TRIANGULATED = (int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH))
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


def _invisible(model: mujoco.MjModel, g: int) -> bool:
    """True for a geom ``mj_ray`` ignores: alpha 0 in its colour, or in its material's."""
    material = int(model.geom_matid[g])
    alpha = model.mat_rgba[material, 3] if material >= 0 else model.geom_rgba[g, 3]
    return bool(alpha == 0)


def triangulable(model: mujoco.MjModel) -> bool:
    """True when every visible geom other than a plane is a box or a mesh."""
    return all(int(t) in _TRIANGULATED or int(t) == _PLANE or _invisible(model, g)
               for g, t in enumerate(model.geom_type))


class TriangleCaster:
    """The boxes and meshes of a posed scene as one Embree scene in the camera frame of ``pose``.

    Attributes:
        geom_of: (n_triangles,) int32 MuJoCo geom id of every triangle.
        face_of: (n_triangles,) float64 number of the planar face a triangle lies on,
            unique within its geom (a box's two triangles per side share one; every mesh
            triangle is its own face).
    """

    includes_planes = False  # planes are the caller's, in closed form

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, pose: CameraPose):
        import open3d as o3d  # here: its import takes 2 to 3 s, and only rendering needs it

        vertices, triangles, geoms, faces = [], [], [], []
        count = 0
        for g in range(model.ngeom):
            kind = int(model.geom_type[g])
            if kind == _PLANE or _invisible(model, g):
                continue
            if kind == int(mujoco.mjtGeom.mjGEOM_BOX):
                local, tri = _BOX_CORNERS * model.geom_size[g], _BOX_TRIANGLES
                face = np.arange(len(tri)) // 2
            else:
                mesh = int(model.geom_dataid[g])
                v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
                f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
                local, tri = model.mesh_vert[v0 : v0 + nv].astype(np.float64), model.mesh_face[f0 : f0 + nf]
                face = np.arange(len(tri))
            world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            vertices.append((world - pose.position) @ pose.rotation)  # camera frame
            triangles.append(tri.astype(np.uint32) + count)
            geoms.append(np.full(len(tri), g, dtype=np.int32))
            faces.append(face.astype(np.float64))
            count += len(local)
        self.geom_of = np.concatenate(geoms) if geoms else np.zeros(0, np.int32)
        self.face_of = np.concatenate(faces) if faces else np.zeros(0)
        self._scene = o3d.t.geometry.RaycastingScene()
        if count:
            self._scene.add_triangles(o3d.core.Tensor(np.concatenate(vertices).astype(np.float32)),
                                      o3d.core.Tensor(np.concatenate(triangles)))

    def cast(self, rays_cam: np.ndarray, max_depth_m: float, faces: bool = True) -> tuple[np.ndarray, ...]:
        """Nearest triangle hit of (n, 3) unit-z camera-frame rays from the camera centre.

        Returns:
            Geom ids (int32, -1: none), depths z (float64 metres, inf: none or beyond
            ``max_depth_m``) and face numbers (:attr:`face_of`, 0 where nothing is hit;
            None without ``faces``).
        """
        import open3d as o3d

        n = rays_cam.shape[0]
        if n == 0 or not len(self.geom_of):
            return np.full(n, -1, np.int32), np.full(n, np.inf), (np.zeros(n) if faces else None)
        rays = np.zeros((n, 6), dtype=np.float32)
        rays[:, 3:] = rays_cam
        # One thread: the render stage already runs one worker process per core.
        hits = self._scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)
        depth = hits["t_hit"].numpy().astype(np.float64)
        hit = np.isfinite(depth) & (depth <= max_depth_m)
        triangle = np.where(hit, hits["primitive_ids"].numpy(), 0).astype(np.int64)
        geom = np.where(hit, self.geom_of[triangle], -1).astype(np.int32)
        depth[~hit] = np.inf
        return geom, depth, (np.where(hit, self.face_of[triangle], 0.0) if faces else None)


def triangle_caster(model: mujoco.MjModel, data: mujoco.MjData, pose: CameraPose) -> TriangleCaster | None:
    """A :class:`TriangleCaster` of the scene, or None when it has curved primitives."""
    return TriangleCaster(model, data, pose) if triangulable(model) else None
