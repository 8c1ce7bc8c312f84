"""The camera model of ``conventions.md`` (projection and its inverse) and angle arithmetic."""

from .angles import angle_diff_deg, finite_heading, wrap_deg
from .camera import (Camera, CameraLike, equivalent_attitude, load_camera, paper_ipm, rays_to_ground,
                     rotation_matrices, rotation_matrix)

__all__ = ["Camera", "CameraLike", "equivalent_attitude", "load_camera", "paper_ipm", "rays_to_ground",
           "rotation_matrices", "rotation_matrix", "angle_diff_deg", "finite_heading", "wrap_deg"]
