"""One MP4 per camera (PyAV, H.264): episodes appended back to back, frame k at k/fps.

Frames carry exact presentation times (time base 1/fps, pts = frame number in the
file), so an episode's frames are found at ``from_timestamp + frame_index / fps``, the
way lerobot's decoder looks them up. A keyframe every 2 frames keeps random access
cheap (lerobot's default GOP).
"""

from __future__ import annotations

import pathlib

import av
import numpy as np

CODEC = "libx264"
PIX_FMT = "yuv420p"
GOP = 2
CRF = 23


class VideoFile:
    """An MP4 being written, frame by frame."""

    def __init__(self, path: pathlib.Path, fps: int, size: int):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.fps = fps
        self.frames = 0
        self._container = av.open(str(path), mode="w")
        stream = self._container.add_stream(
            CODEC, rate=fps, options={"crf": str(CRF), "g": str(GOP), "preset": "veryfast"}
        )
        stream.width = stream.height = size
        stream.pix_fmt = PIX_FMT
        self._stream = stream

    def write(self, frames: np.ndarray) -> tuple[float, float]:
        """Append (N, H, W, 3) uint8 frames; return their (from, to) timestamps [s]."""
        start = self.frames
        for image in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = self.frames  # the codec's time base is 1/fps
            self._container.mux(self._stream.encode(frame))
            self.frames += 1
        return start / self.fps, self.frames / self.fps

    def close(self) -> None:
        """Flush the encoder and close the file."""
        self._container.mux(self._stream.encode(None))
        self._container.close()


def video_info(path: pathlib.Path) -> dict:
    """The ``info`` entry of a video feature, probed from the file as lerobot does."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return {
            "video.height": stream.height,
            "video.width": stream.width,
            "video.codec": stream.codec.canonical_name,
            "video.pix_fmt": stream.pix_fmt,
            "video.fps": int(stream.base_rate),
            "video.channels": 3,
            "has_audio": len(container.streams.audio) > 0,
            "is_depth_map": False,
        }
