"""LeRobot v3.0 datasets from teleop sessions (``python -m teleop.export``).

Written with pyarrow and PyAV, laid out as lerobot 0.6's own writer does (``meta/``,
``data/``, ``videos/``), without depending on lerobot.
"""

from .errors import ExportError
from .features import dataset_features
from .writer import DatasetWriter

__all__ = ["DatasetWriter", "ExportError", "dataset_features"]
