"""Output paths checked before a session: files and folders."""

from pathlib import Path

import pytest

from teleop.outputs import OutputError, check_writable, check_writable_folder


def test_a_missing_folder_under_a_writable_one_is_fine_and_not_created(tmp_path):
    assert check_writable_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    assert list(tmp_path.iterdir()) == []  # the probe file is gone


def test_a_folder_under_a_file_or_a_file_as_folder_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputError, match="is not a folder"):
        check_writable_folder(f / "sub")
    with pytest.raises(OutputError, match="is a file: give a folder"):
        check_writable_folder(f)
    with pytest.raises(OutputError, match="is not a folder"):
        check_writable(f / "log.npz")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_folder_no_one_can_write_in_is_refused():
    # /proc takes no new files, not even from root (permission bits would not tell).
    with pytest.raises(OutputError, match="cannot write into the output folder /proc/figures"):
        check_writable_folder("/proc/figures")
