"""The LeRobot v3.0 layout, written episode by episode (lerobot 0.6 ``datasets/``).

    meta/info.json                  codebase_version "v3.0", fps, features, totals, paths
    meta/stats.json                 every feature's statistics over the dataset
    meta/tasks.parquet              task (the index) -> task_index
    meta/episodes/chunk-000/file-000.parquet
                                    one row per episode: length, data and video ranges,
                                    the episode's stats as stats/<feature>/<stat>
    data/chunk-000/file-000.parquet one row per frame: the numeric features, index,
                                    episode_index, frame_index, timestamp, task_index
    videos/<image key>/chunk-000/file-000.mp4

Everything fits in chunk 0, file 0 until a file passes lerobot's sizes (100 MB of
data, 200 MB of video per file); :meth:`DatasetWriter.add_episode` refuses an episode
that would pass them rather than write a layout lerobot would split differently.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import ExportError
from .features import image_key
from .stats import aggregate, feature_stats, image_stats
from .video import VideoFile, video_info

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
ARROW_TYPES = {"float32": pa.float32(), "int64": pa.int64()}


def _as_list(value: np.ndarray) -> list:
    return np.asarray(value).tolist()


def tasks_table(tasks: dict[str, int]) -> pa.Table:
    """``meta/tasks.parquet`` as pandas writes a frame indexed by ``task`` (lerobot reads
    it with ``pd.read_parquet`` and looks tasks up by that index).
    """
    table = pa.table(
        {"task_index": pa.array(list(tasks.values()), pa.int64()), "task": list(tasks)}
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode",
             "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}
        ],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }  # fmt: skip
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})


class DatasetWriter:
    """Append episodes to a new dataset folder; :meth:`finish` writes the metadata."""

    def __init__(
        self,
        root: pathlib.Path,
        fps: int,
        features: dict[str, dict],
        robot_type: str,
        cameras: list[str],
        size: int,
    ):
        self.root = root
        self.fps = fps
        self.features = features
        self.robot_type = robot_type
        self.cameras = cameras
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict] = []
        self.episode_stats: list[dict[str, dict]] = []
        self.total_frames = 0
        self._numeric = [k for k, f in features.items() if f["dtype"] in ARROW_TYPES]
        self._schema = pa.schema([(k, self._arrow_type(features[k])) for k in self._numeric])
        data_path = root / DATA_PATH.format(chunk_index=0, file_index=0)
        data_path.parent.mkdir(parents=True, exist_ok=True)
        self._data = pq.ParquetWriter(data_path, self._schema)
        self._data_path = data_path
        self._closed = False
        self._videos = {
            c: VideoFile(
                root / VIDEO_PATH.format(video_key=image_key(c), chunk_index=0, file_index=0),
                fps,
                size,
            )
            for c in cameras
        }

    @staticmethod
    def _arrow_type(feature: dict) -> pa.DataType:
        base = ARROW_TYPES[feature["dtype"]]
        n = feature["shape"][0]
        return base if feature["shape"] == [1] else pa.list_(base, n)

    def add_episode(
        self, columns: dict[str, np.ndarray], frames: dict[str, np.ndarray], task: str
    ) -> int:
        """Write one episode; return its index.

        Args:
            columns: The numeric features other than the five default ones, (N, d)
                arrays per feature key.
            frames: (N, H, W, 3) uint8 per camera.
            task: The task's words.

        """
        n = len(next(iter(columns.values())))
        if n < 2:
            raise ExportError("an episode needs at least 2 frames (lerobot's stats need 2)")
        index = len(self.episodes)
        task_index = self.tasks.setdefault(task, len(self.tasks))
        frame_index = np.arange(n)
        data = {
            **{k: np.asarray(v, np.float32) for k, v in columns.items()},
            "timestamp": (frame_index / self.fps).astype(np.float32),
            "frame_index": frame_index,
            "episode_index": np.full(n, index),
            "index": self.total_frames + frame_index,
            "task_index": np.full(n, task_index),
        }
        arrays = []
        for key in self._numeric:
            values = data[key]
            kind = self._schema.field(key).type
            if pa.types.is_fixed_size_list(kind):
                flat = pa.array(values.reshape(-1), kind.value_type)
                arrays.append(pa.FixedSizeListArray.from_arrays(flat, kind.list_size))
            else:
                arrays.append(pa.array(values, kind))
        self._data.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        stats = {k: feature_stats(data[k]) for k in self._numeric}
        row = {
            "episode_index": index,
            "tasks": [task],
            "length": n,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": self.total_frames,
            "dataset_to_index": self.total_frames + n,
        }
        for camera in self.cameras:
            if len(frames[camera]) != n:
                raise ExportError(f"camera {camera}: {len(frames[camera])} frames for {n} rows")
            start, end = self._videos[camera].write(frames[camera])
            key = image_key(camera)
            row |= {
                f"videos/{key}/chunk_index": 0,
                f"videos/{key}/file_index": 0,
                f"videos/{key}/from_timestamp": start,
                f"videos/{key}/to_timestamp": end,
            }
            stats[key] = image_stats(frames[camera])
        for key, feature_stat in stats.items():
            for name, value in feature_stat.items():
                row[f"stats/{key}/{name}"] = _as_list(value)
        row |= {"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
        self.episodes.append(row)
        self.episode_stats.append(stats)
        self.total_frames += n
        self._check_sizes()
        return index

    def _check_sizes(self) -> None:
        too_big = [
            str(v.path) for v in self._videos.values()
            if v.path.exists() and v.path.stat().st_size > VIDEO_FILE_MB * 2**20
        ]  # fmt: skip
        if too_big:
            raise ExportError(
                f"{too_big[0]} passed {VIDEO_FILE_MB} MB: export fewer sessions per dataset"
            )

    def close(self) -> None:
        """Close the data file and the videos (idempotent; :meth:`finish` calls it)."""
        if self._closed:
            return
        self._closed = True
        self._data.close()
        for video in self._videos.values():
            video.close()

    def finish(self) -> None:
        """Close the data and videos, then write the episodes, tasks, stats and info."""
        self.close()
        if self._data_path.stat().st_size > DATA_FILE_MB * 2**20:
            raise ExportError(f"the data file passed {DATA_FILE_MB} MB: export fewer sessions")
        meta = self.root / "meta"
        episodes_path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), episodes_path)
        pq.write_table(tasks_table(self.tasks), meta / "tasks.parquet")
        keys = self.episode_stats[0].keys()
        stats = {k: aggregate([s[k] for s in self.episode_stats]) for k in keys}
        write_json({k: {n: _as_list(v) for n, v in s.items()} for k, s in stats.items()},
                   meta / "stats.json")  # fmt: skip
        features = json.loads(json.dumps(self.features))
        for camera, video in self._videos.items():
            features[image_key(camera)]["info"] = video_info(video.path)
        write_json(
            {
                "codebase_version": CODEBASE_VERSION,
                "fps": self.fps,
                "features": features,
                "total_episodes": len(self.episodes),
                "total_frames": self.total_frames,
                "total_tasks": len(self.tasks),
                "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": DATA_FILE_MB,
                "video_files_size_in_mb": VIDEO_FILE_MB,
                "data_path": DATA_PATH,
                "video_path": VIDEO_PATH,
                "robot_type": self.robot_type,
                "splits": {"train": f"0:{len(self.episodes)}"},
            },
            meta / "info.json",
        )


def write_json(value: dict, path: pathlib.Path) -> None:
    """JSON as lerobot writes it (4-space indent, UTF-8)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=4, ensure_ascii=False))
