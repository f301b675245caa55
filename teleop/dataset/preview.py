"""``python -m teleop.dataset.preview DATASET``: a picture of an episode's camera frames.

Decodes each camera's video with PyAV (as a trainer would read it) and lays out
``--frames`` evenly spaced frames of episode ``--episode``, one row per camera, into
``figures/dataset_frames.png``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import av
import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq

from ..outputs import FIGURE_FORMATS, OutputError, check_writable

DEFAULT_OUT = "figures/dataset_frames.png"


def episode_frames(root: pathlib.Path, key: str, lo: int, hi: int, picks: np.ndarray):
    """Frames ``picks`` (dataset indices in [lo, hi)) of a camera's video."""
    path = root / f"videos/{key}/chunk-000/file-000.mp4"
    wanted = set(int(i) for i in picks)
    frames = {}
    with av.open(str(path)) as container:
        for n, frame in enumerate(container.decode(video=0)):
            if n in wanted:
                frames[n] = frame.to_ndarray(format="rgb24")
            if n >= hi:
                break
    return [frames[int(i)] for i in picks]


def _reason(exc: Exception) -> str:
    """What went wrong, in words: a missing file by its name, a missing key as such."""
    if isinstance(exc, FileNotFoundError):
        return f"no such file {exc.filename or exc}"
    if isinstance(exc, KeyError):
        return f"no {exc} in it (not a dataset this exporter wrote?)"
    return str(exc)


def main(argv: list[str] | None = None) -> int:
    """Write the picture; 2 with one line on stderr if the dataset cannot be read, 130
    on Ctrl-C (no picture then).
    """
    try:
        return _preview(argv)
    except KeyboardInterrupt:
        print("preview: interrupted; no picture written", file=sys.stderr)
        return 130


def _preview(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="python -m teleop.dataset.preview", description=__doc__)
    p.add_argument("dataset")
    p.add_argument("--episode", type=int, default=0)
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--out", default=DEFAULT_OUT)
    args = p.parse_args(argv)
    if args.frames < 1 or args.episode < 0:
        p.error("--frames must be >= 1 and --episode >= 0")
    kind = pathlib.Path(args.out).suffix.removeprefix(".").lower() or "png"
    root = pathlib.Path(args.dataset)
    try:
        check_writable(args.out, "picture", FIGURE_FORMATS)
    except OutputError as exc:
        print(f"preview: error: {exc}", file=sys.stderr)
        return 2
    try:
        info = json.loads((root / "meta/info.json").read_text())
        episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
        lo = episodes["dataset_from_index"][args.episode]
        hi = episodes["dataset_to_index"][args.episode]
        keys = [k for k, f in info["features"].items() if f["dtype"] == "video"]
        if not keys:
            raise ValueError("it has no video features")
        fps = info["fps"]
        picks = np.linspace(lo, hi - 1, args.frames).round().astype(int)
        frames = {key: episode_frames(root, key, lo, hi, picks) for key in keys}
        task = pq.read_table(root / "meta/tasks.parquet").column("task")[0].as_py()
    except (OSError, ValueError, KeyError, IndexError, TypeError, av.FFmpegError) as exc:
        print(
            f"preview: error: cannot read {root} episode {args.episode}: {_reason(exc)}",
            file=sys.stderr,
        )
        return 2
    fig, axes = plt.subplots(len(keys), args.frames, figsize=(2.2 * args.frames, 2.4 * len(keys)))
    axes = np.atleast_2d(axes)
    for row, key in enumerate(keys):
        for col, image in enumerate(frames[key]):
            ax = axes[row, col]
            ax.imshow(image)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"t = {(picks[col] - lo) / fps:.1f} s", fontsize=9)
            if col == 0:
                ax.set_ylabel(key.removeprefix("observation.images."), fontsize=10)
    fig.suptitle(f"{root.name}, episode {args.episode}: {task!r} ({fps} fps)", fontsize=10)
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    try:  # a picture is whole or absent, however the write ends
        fig.savefig(partial, dpi=100, format=kind)
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    print(f"Wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
