"""The dataset's features (``meta/info.json``), named for the robot they come from.

``observation.state`` and ``action`` are the arm's joints and the gripper opening, as
LeRobot's arm datasets have them (``action`` = the commanded joint positions and the
gripper command); ``action.ee_twist`` is the TCP twist the operator commanded and
``observation.state.ee_pose`` the measured TCP pose; one video per camera.
"""

from __future__ import annotations

from controller import Robot

DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
"""The columns every LeRobot dataset has (lerobot ``utils/constants.py``)."""
TWIST_NAMES = ["vx", "vy", "vz", "wx", "wy", "wz"]
"""[m/s, rad/s], world axes."""
POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]
"""[m], unit quaternion, the TCP in the world."""


def joint_names(robot: Robot) -> list[str]:
    """The state and action names: the arm joints, then the gripper opening."""
    return [*robot.arm_joints, "gripper"]


def image_key(camera: str) -> str:
    """The feature key of a camera's video."""
    return f"observation.images.{camera}"


def dataset_features(robot: Robot, cameras: list[str], size: int) -> dict[str, dict]:
    """Every feature with its dtype, shape and names (video info is added once encoded)."""
    names = joint_names(robot)
    features = {
        "observation.state": {"dtype": "float32", "shape": [len(names)], "names": names},
        "observation.state.ee_pose": {"dtype": "float32", "shape": [7], "names": POSE_NAMES},
        "action": {"dtype": "float32", "shape": [len(names)], "names": names},
        "action.ee_twist": {"dtype": "float32", "shape": [6], "names": TWIST_NAMES},
    }
    for camera in cameras:
        features[image_key(camera)] = {
            "dtype": "video",
            "shape": [size, size, 3],
            "names": ["height", "width", "channels"],
        }
    return {**features, **DEFAULT_FEATURES}
