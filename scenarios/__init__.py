"""The parking world, in five rooms (docs/architecture.md, "The world's rooms"): ``tools``
(the shared command-line and Ray tools), ``core`` (the model of the lot), ``tasks`` (what to
drive), ``sim`` (the pybullet and kinematic worlds, the episode runner) and ``render`` (cameras,
sensors, the GL renderer, top views).

Importing the package registers the Gymnasium environment ``E2EParking-v0``.
Heavy modules (pybullet) load lazily: ``from scenarios import ParkingWorld`` imports them.
"""

from scenarios.core import lot
from scenarios.core.lot import Pose2D, slot, start_pose
from scenarios.core.scene import SceneSpec, generate_scene
from scenarios.core.types import Collision, StepResult, World
from scenarios.core.weather import WEATHERS


def __getattr__(name):
    if name == "ParkingWorld":
        from scenarios.sim import world

        return getattr(world, name)
    if name in ("CameraRig", "bev_ground_truth"):
        from scenarios.render import sensors

        return getattr(sensors, name)
    raise AttributeError(name)


def _register() -> None:
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; tolerate its absence for pure-maths users
        return
    if "E2EParking-v0" not in gymnasium.registry:
        gymnasium.register(id="E2EParking-v0", entry_point="scenarios.env:E2EParkingEnv",
                           max_episode_steps=None)


_register()

__all__ = ["lot", "Pose2D", "slot", "start_pose", "SceneSpec", "generate_scene", "WEATHERS",
           "Collision", "StepResult", "World", "ParkingWorld", "CameraRig", "bev_ground_truth"]
