"""Scripted pick-and-place demonstrations, exported as a LeRobot v3.0 dataset and read back.

Two sessions (seeds 1 and 2, two episodes each) are recorded by the scripted operator
flying the QP in physics, then exported; every file is read back with pyarrow and PyAV
and checked against the data and numpy. lerobot itself is used only when importable.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import av
import mujoco
import numpy as np
import pyarrow.parquet as pq
import pytest

from controller import load_robot
from teleop.dataset import preview
from teleop.dataset.frames import frame_ticks
from teleop.dataset.stats import aggregate, feature_stats
from teleop.scenes import PickCube
from teleop.session_log import SessionLog, load_log

FPS, SIZE = 15, 96
CAMERAS = ("front", "wrist")


def run(module, *args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", module, *map(str, args)],
        capture_output=True, text=True, timeout=timeout, env=dict(os.environ),
    )  # fmt: skip


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos")
    paths = []
    for seed in (1, 2):
        log = root / f"pick-{seed}.npz"
        r = run("teleop", "--scene", "pick_cube", "--sim", "physics", "--script", "pick",
                "--episodes", 2, "--seed", seed, "--log", log, "--plot", root / f"c{seed}.png")  # fmt: skip
        assert r.returncode == 0, r.stderr
        paths.append(log)
    return paths


@pytest.fixture(scope="module")
def dataset(sessions, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "pick"
    r = run("teleop.export", *sessions, "--out", out, "--fps", FPS, "--size", SIZE)
    assert r.returncode == 0, r.stderr
    assert "rendering" in r.stderr  # the progress bar
    return out


def test_the_scripted_pick_succeeds_on_several_seeds(sessions):
    draws = []
    for path in sessions:
        log = load_log(path)
        episodes = log.meta["episodes"]
        done = [e for e in episodes if e["outcome"] != "unfinished"]
        assert [e["outcome"] for e in done] == ["success", "success"]
        assert all(e["detected_success"] for e in done)  # the scene's own test agreed
        draws += [(e["reset"]["cube_x"], e["reset"]["cube_y"]) for e in episodes]
        a = log.arrays
        for e in done:  # success shows only at the end, after the release
            success = a["success"][e["start"] : e["end"]]
            assert success[-1] == 1 and success[: len(success) // 2].sum() == 0
        assert set(a["status"]) <= {"tracking", "at joint limit", "near collision"}
    assert len(set(draws)) == len(draws)  # a new cube pose every episode and seed


def test_the_log_holds_the_full_state_to_rerender_any_tick(sessions, panda_scene):
    log = load_log(sessions[0])
    model = panda_scene.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = log.arrays["state"]
    assert state.shape[1] == mujoco.mj_stateSize(model, spec)
    data = mujoco.MjData(model)
    for tick in (0, 200, len(state) - 1):
        mujoco.mj_setState(model, data, state[tick], spec)
        np.testing.assert_array_equal(data.qpos, log.arrays["q_plant"][tick])


@pytest.fixture(scope="module")
def panda_scene():
    return load_robot("panda", edit=PickCube().edit)


def read(dataset):
    info = json.loads((dataset / "meta/info.json").read_text())
    data = pq.read_table(dataset / "data/chunk-000/file-000.parquet")
    episodes = pq.read_table(dataset / "meta/episodes/chunk-000/file-000.parquet")
    tasks = pq.read_table(dataset / "meta/tasks.parquet")
    stats = json.loads((dataset / "meta/stats.json").read_text())
    return info, data, episodes, tasks, stats


def test_layout_and_info_are_lerobot_v3(dataset):
    files = sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*") if p.is_file())
    assert files == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        *(f"videos/observation.images.{c}/chunk-000/file-000.mp4" for c in CAMERAS),
    ]
    info, data, episodes, tasks, _ = read(dataset)
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert info["robot_type"] == "panda" and info["splits"] == {"train": "0:4"}
    assert info["total_episodes"] == 4 == episodes.num_rows
    assert info["total_frames"] == data.num_rows and info["total_tasks"] == 1
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    f = info["features"]
    assert (
        f["observation.state"]["shape"] == [8] and f["observation.state"]["names"][-1] == "gripper"
    )
    assert f["action"]["names"] == f["observation.state"]["names"]
    assert f["observation.images.front"]["info"]["video.codec"] == "h264"
    assert f["observation.images.wrist"]["shape"] == [SIZE, SIZE, 3]
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert key in f and key in data.column_names
    assert set(data.column_names) == {k for k, v in f.items() if v["dtype"] != "video"}
    # tasks.parquet: pandas index "task" -> task_index, as lerobot reads it.
    assert tasks.column("task").to_pylist() == ["pick the cube and place it in the green square"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]


def test_indices_are_contiguous_and_timestamps_are_frame_over_fps(dataset):
    _, data, episodes, _, _ = read(dataset)
    d = {
        k: data.column(k).to_numpy()
        for k in ("index", "episode_index", "frame_index", "timestamp", "task_index")
    }
    np.testing.assert_array_equal(d["index"], np.arange(data.num_rows))
    np.testing.assert_array_equal(np.unique(d["episode_index"]), np.arange(4))
    assert np.all(np.diff(d["episode_index"]) >= 0)
    ep = episodes.to_pydict()
    for i in range(4):
        rows = d["episode_index"] == i
        n = int(rows.sum())
        assert ep["length"][i] == n
        assert (ep["dataset_from_index"][i], ep["dataset_to_index"][i]) == tuple(
            d["index"][rows][[0, -1]] + [0, 1]
        )
        np.testing.assert_array_equal(d["frame_index"][rows], np.arange(n))
    np.testing.assert_allclose(
        d["timestamp"], (d["frame_index"] / FPS).astype(np.float32), rtol=0, atol=0
    )
    assert data.schema.field("timestamp").type == "float"


def test_video_frames_agree_with_the_data_and_show_the_arm(dataset):
    _, data, episodes, _, _ = read(dataset)
    ep = episodes.to_pydict()
    for camera in CAMERAS:
        key = f"observation.images.{camera}"
        with av.open(str(dataset / f"videos/{key}/chunk-000/file-000.mp4")) as container:
            stream = container.streams.video[0]
            frames, times = [], []
            for frame in container.decode(stream):
                frames.append(frame.to_ndarray(format="rgb24"))
                times.append(float(frame.pts * frame.time_base))
        frames = np.stack(frames)
        assert len(frames) == data.num_rows and frames.shape[1:] == (SIZE, SIZE, 3)
        np.testing.assert_allclose(times, np.arange(len(frames)) / FPS, atol=1e-6)
        for i in range(4):
            lo, hi = ep["dataset_from_index"][i], ep["dataset_to_index"][i]
            assert ep[f"videos/{key}/from_timestamp"][i] == pytest.approx(lo / FPS)
            assert ep[f"videos/{key}/to_timestamp"][i] == pytest.approx(hi / FPS)
            first, middle = frames[lo].astype(float), frames[(lo + hi) // 2].astype(float)
            assert first.std() > 20  # not blank
            moved = np.abs(first - middle).max(axis=2) > 40
            assert moved.mean() > 0.02, f"{camera}: nothing moved in episode {i}"
        # The Panda is white: the front camera sees it in every frame.
        if camera == "front":
            white = (frames.min(axis=3) > 200).mean(axis=(1, 2))
            assert white.min() > 0.005


def test_stats_equal_numpy_over_the_data(dataset):
    _, data, episodes, _, stats = read(dataset)
    ep = episodes.to_pydict()
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    assert state.dtype == np.float32 and state.shape[1] == 8
    for i in range(4):
        lo, hi = ep["dataset_from_index"][i], ep["dataset_to_index"][i]
        x = state[lo:hi].astype(np.float64)
        np.testing.assert_allclose(ep["stats/observation.state/mean"][i], x.mean(0), rtol=1e-12)
        np.testing.assert_allclose(
            ep["stats/observation.state/std"][i], x.std(0), rtol=1e-12, atol=1e-15
        )
        np.testing.assert_allclose(
            ep["stats/observation.state/q50"][i], np.quantile(x, 0.5, axis=0)
        )
        assert ep["stats/observation.state/count"][i] == [hi - lo]
        img = np.asarray(ep["stats/observation.images.front/mean"][i])
        assert img.shape == (3, 1, 1) and np.all((0 < img) & (img < 1))
    s = stats["observation.state"]
    np.testing.assert_allclose(s["mean"], state.astype(np.float64).mean(0), rtol=1e-9)
    np.testing.assert_allclose(s["std"], state.astype(np.float64).std(0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(s["min"], state.min(0), rtol=1e-6)
    np.testing.assert_allclose(s["max"], state.max(0), rtol=1e-6)
    assert s["count"] == [len(state)]
    assert set(stats) == {
        k for k in json.loads((dataset / "meta/info.json").read_text())["features"]
    }


def test_action_is_the_next_command_and_the_gripper_closes_on_the_cube(dataset):
    _, data, _, _, _ = read(dataset)
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    action = np.stack(data.column("action").to_numpy(zero_copy_only=False))
    # The arm follows its commands: the next state is close to this action.
    same = data.column("episode_index").to_numpy()
    cont = same[1:] == same[:-1]
    assert np.abs(state[1:, :7][cont] - action[:-1, :7][cont]).max() < 0.05
    # Gripper command 0.08 (open) or 0 (closed); the fingers stop on the 4.5 cm cube.
    assert set(np.round(action[:, 7].astype(float), 4)) == {0.0, 0.08}
    closed = action[:, 7] == 0
    assert np.median(state[closed, 7]) == pytest.approx(0.045, abs=0.006)


def test_stats_helpers_match_numpy_on_random_data():
    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(n, 3)) for n in (5, 17, 40)]
    agg = aggregate([feature_stats(p) for p in parts])
    whole = np.concatenate(parts)
    np.testing.assert_allclose(agg["mean"], whole.mean(0))
    np.testing.assert_allclose(agg["std"], whole.std(0))
    np.testing.assert_allclose(agg["min"], whole.min(0))
    assert agg["count"] == [62]
    assert np.all(agg["q01"] <= np.quantile(whole, 0.01, axis=0) + 1e-12)


def test_frames_resample_to_the_latest_tick_with_a_next_one():
    ticks = frame_ticks(100, 161, rate=60.0, fps=30)
    np.testing.assert_array_equal(ticks, 100 + 2 * np.arange(30))
    assert frame_ticks(0, 1, 60.0, 30).size == 0


def dataset_left(tmp_path):
    return sorted(p.name for p in tmp_path.iterdir() if p.name.startswith((".out", "out")))


def test_bad_sessions_are_one_line_errors_and_leave_nothing(tmp_path, sessions):
    kinematic = tmp_path / "kin.npz"
    assert (
        run(
            "teleop", "--script", "circle", "--log", kinematic, "--plot", tmp_path / "k.png"
        ).returncode
        == 0
    )
    physics = tmp_path / "phys.npz"
    assert (
        run(
            "teleop",
            "--script",
            "circle",
            "--sim",
            "physics",
            "--log",
            physics,
            "--plot",
            tmp_path / "p.png",
        ).returncode
        == 0
    )
    empty = SessionLog({"robot": "panda", "rate": 60.0, "raw_names": []}).save(
        tmp_path / "empty.npz"
    )
    no_state = tmp_path / "nostate.npz"
    log = load_log(sessions[0])
    arrays = {k: v for k, v in log.arrays.items() if k != "state"}
    np.savez(no_state, meta=np.array(json.dumps(log.meta)), **arrays)
    cases = {
        kinematic: "kinematic plant",
        physics: "has no episodes",
        empty: "holds no ticks",
        no_state: "no full MuJoCo state",
        tmp_path / "missing.npz": "does not exist",
    }
    for path, message in cases.items():
        r = run("teleop.export", path, "--out", tmp_path / "out")
        assert r.returncode == 2 and message in r.stderr, (path, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
        assert dataset_left(tmp_path) == []


@pytest.mark.parametrize(
    "flags, says",
    [
        (["--fps", "61"], "above the sessions' control rate (60 Hz)"),
        (["--size", "482"], "renders at most 480 px"),
        (["--size", "255"], "must be an even number of pixels >= 16"),
        (["--size", "8"], "must be an even number of pixels >= 16"),
        (["SAME"], "is given twice"),
    ],
)
def test_bad_export_values_are_one_line_errors_and_leave_nothing(tmp_path, sessions, flags, says):
    flags = [str(sessions[0]) if f == "SAME" else f for f in flags]
    r = run("teleop.export", sessions[0], *flags, "--out", tmp_path / "out")
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "rendering" not in r.stderr
    assert dataset_left(tmp_path) == []


def test_an_existing_output_folder_is_refused_untouched(tmp_path, sessions):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run("teleop.export", sessions[0], "--out", out)
    assert r.returncode == 2 and "exists" in r.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_lerobot_loads_the_dataset_and_takes_a_batch(dataset):
    lerobot_dataset = pytest.importorskip(
        "lerobot.datasets.lerobot_dataset",
        reason="lerobot is not installed (it needs torch and Python >= 3.12)",
    )
    ds = lerobot_dataset.LeRobotDataset(
        "local/pick", root=dataset, delta_timestamps={"action": [0.0, 1 / FPS]}
    )
    item = ds[5]
    assert tuple(item["action"].shape) == (2, 8)
    assert tuple(item["observation.images.front"].shape) == (3, SIZE, SIZE)


def test_a_success_the_scene_did_not_confirm_is_kept_with_a_note(tmp_path, sessions):
    log = load_log(sessions[0])
    meta = dict(log.meta)
    meta["episodes"] = [dict(e) for e in meta["episodes"]]
    meta["episodes"][0]["detected_success"] = False  # the operator pressed Enter early
    edited = tmp_path / "edited.npz"
    np.savez(edited, meta=np.array(json.dumps(meta)), **log.arrays)
    r = run("teleop.export", edited, "--out", tmp_path / "ds", "--fps", 5, "--size", 32)
    assert r.returncode == 0, r.stderr
    assert "episode 0 was ended as a success but the scene's success test did not hold" in r.stderr
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["total_episodes"] == 2  # kept: the operator's call


def test_preview_draws_the_frames_and_refuses_a_broken_dataset_in_one_line(dataset, tmp_path):
    out = tmp_path / "frames.png"
    assert preview.main([str(dataset), "--frames", "3", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    broken = tmp_path / "broken"
    subprocess.run(["cp", "-r", str(dataset), str(broken)], check=True)
    (broken / "videos/observation.images.front/chunk-000/file-000.mp4").unlink()
    r = run("teleop.dataset.preview", broken, "--out", tmp_path / "b.png")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "no such file" in r.stderr and "observation.images.front" in r.stderr
    info = json.loads((broken / "meta/info.json").read_text())
    del info["features"]
    (broken / "meta/info.json").write_text(json.dumps(info))
    r = run("teleop.dataset.preview", broken, "--out", tmp_path / "b.png")
    assert r.returncode == 2 and "no 'features' in it" in r.stderr and r.stderr.count("\n") == 1
    r = run("teleop.dataset.preview", dataset, "--out", "/proc/frames.png")
    assert r.returncode == 2 and "cannot write the picture to /proc/frames.png" in r.stderr
    r = run("teleop.dataset.preview", dataset, "--out", tmp_path / "frames.xyz")
    assert r.returncode == 2 and "cannot write the picture as .xyz" in r.stderr
    assert r.stderr.count("\n") == 1
    assert not (tmp_path / "b.png").exists()


def test_preview_interrupted_while_writing_leaves_no_picture(
    dataset, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "frames.png"
    real_savefig = preview.plt.Figure.savefig

    def interrupted(fig, path, **kw):
        real_savefig(fig, path, **kw)  # a whole file on disk, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(preview.plt.Figure, "savefig", interrupted)
    assert preview.main([str(dataset), "--frames", "2", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "preview: interrupted; no picture written\n"
    assert list(tmp_path.iterdir()) == []  # neither the picture nor its partial file
