"""Synthetic depth: camera model, Kinect v1 sensor model, plane removal, noise statistics.

Pure array functions on depth images in metres (float32, NaN = no measurement) in the
OpenCV camera frame (x right, y down, z forward). Submodules:

- :mod:`stages.depth.camera`: :class:`Intrinsics`, pixel rays, back-projection, projection;
- :mod:`stages.depth.kinect`: :class:`KinectParams`, :func:`simulate_kinect`, uint16 mm I/O;
- :mod:`stages.depth.planes`: RANSAC ground-plane removal (imports Open3D, so it is not
  re-exported here);
- :mod:`stages.depth.patch_stats`: the patch-fit noise protocol and quantisation step.
"""

from stages.depth.camera import Intrinsics, backproject, pixel_rays, project
from stages.depth.kinect import KinectParams, from_millimetres_u16, simulate_kinect, to_millimetres_u16
from stages.depth.patch_stats import fit_patches, median_sigma_by_depth, quantisation_step

__all__ = [
    "Intrinsics",
    "KinectParams",
    "backproject",
    "fit_patches",
    "from_millimetres_u16",
    "median_sigma_by_depth",
    "pixel_rays",
    "project",
    "quantisation_step",
    "simulate_kinect",
    "to_millimetres_u16",
]
