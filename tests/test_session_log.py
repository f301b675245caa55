import json
import zipfile

import numpy as np
import pytest

from controller import DLSController, QPController, SessionLogError
from teleop.devices import DeviceCommand, command_from_keys
from teleop.scripts import from_log
from teleop.session import Session
from teleop.session_log import load_log, with_suffix


@pytest.fixture
def saved(panda, tmp_path):
    s = Session(panda, {"qp": QPController(panda), "dls": DLSController(panda)}, "qp")
    for k in range(30):
        s.step(command_from_keys({"w"} if k < 15 else {"up"}))
    return s, s.log.save(tmp_path / "session")


def test_round_trip_and_suffix(saved, panda):
    session, path = saved
    assert path.suffix == ".npz" and with_suffix("a/b.log").suffix == ".log"
    log = load_log(path, robot="panda")
    assert len(log) == 30
    np.testing.assert_allclose(log.arrays["q"][-1], session.controller.q)
    assert log.arrays["held"][0] == "w" and log.meta["robot"] == "panda"


def test_replay_reproduces_the_session_exactly(saved, panda):
    session, path = saved
    replay = Session(panda, {"qp": QPController(panda), "dls": DLSController(panda)}, "qp")
    for tick in from_log(load_log(path)):
        replay.step(DeviceCommand(twist=tick.twist, actions=tick.actions, in_world=True))
    np.testing.assert_array_equal(replay.log.arrays()["q"], session.log.arrays()["q"])


def test_missing_file(tmp_path):
    with pytest.raises(SessionLogError, match="does not exist"):
        load_log(tmp_path / "nope.npz")


def test_a_folder_names_its_logs(saved, tmp_path):
    with pytest.raises(SessionLogError, match=r"is a folder, not a session log: .*\*\.npz"):
        load_log(tmp_path)


def test_a_file_that_is_no_archive(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not a log")
    with pytest.raises(SessionLogError, match="not an .npz archive"):
        load_log(text)


def test_truncated_file(saved, tmp_path):
    _, path = saved
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[:500])
    with pytest.raises(SessionLogError, match="truncated"):
        load_log(cut)


def test_malformed_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("t,q\n1,2\n")
    with pytest.raises(SessionLogError):
        load_log(bad)


def _rewrite(path, out, **changes):
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    meta = json.loads(str(data["meta"]))
    meta.update(changes.pop("meta", {}))
    data["meta"] = np.array(json.dumps(meta))
    data.update(changes)
    np.savez(out, **data)
    return out


def test_other_robot_and_version_and_format(saved, tmp_path):
    _, path = saved
    with pytest.raises(SessionLogError, match="recorded on robot 'panda'.*--robot panda"):
        load_log(path, robot="iiwa14")
    with pytest.raises(SessionLogError, match="version 99"):
        load_log(_rewrite(path, tmp_path / "v.npz", meta={"version": 99}))
    with pytest.raises(SessionLogError, match="not a safe-teleop-session"):
        load_log(_rewrite(path, tmp_path / "f.npz", meta={"format": "other"}))
    with pytest.raises(SessionLogError, match="rows"):
        load_log(_rewrite(path, tmp_path / "n.npz", cond=np.ones(3)))


def test_pickled_arrays_are_refused(saved, tmp_path):
    _, path = saved
    evil = tmp_path / "evil.npz"
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    data["held"] = np.array([object()] * 30, dtype=object)
    np.savez(evil, **data)
    with zipfile.ZipFile(evil) as z:
        assert "held.npy" in z.namelist()
    with pytest.raises(SessionLogError):
        load_log(evil)
