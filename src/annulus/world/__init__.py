"""The drop-test world of WORLD.md: models, cameras, building and air, as frozen dataclasses."""

from annulus.world.registry import (
    WORLD,
    CameraSpec,
    Intrinsics,
    Marks,
    Model,
    Pose,
    World,
    camera_profile,
    camera_profiles,
    model,
    models,
)

__all__ = [
    "WORLD", "CameraSpec", "Intrinsics", "Marks", "Model", "Pose", "World",
    "camera_profile", "camera_profiles", "model", "models",
]
