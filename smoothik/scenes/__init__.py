"""Case studies, registered by name for :func:`run_scene` and ``smoothik run``."""

from smoothik.scenes import (  # noqa: F401  (registers the scenes)
    chain,
    humanoids,
    selfcollision,
    talos,
)
from smoothik.scenes.base import (
    Scene,
    SceneRun,
    SceneSetup,
    SceneUpdate,
    get_scene,
    register,
    run_scene,
    scene_names,
    scene_updates,
)

DEFAULT_SCENE = "pick-a-book"

__all__ = [
    "DEFAULT_SCENE",
    "Scene",
    "SceneRun",
    "SceneSetup",
    "SceneUpdate",
    "get_scene",
    "register",
    "run_scene",
    "scene_names",
    "scene_updates",
]
