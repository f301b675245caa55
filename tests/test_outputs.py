"""Output paths checked before a session: files and folders."""

from pathlib import Path

import pytest

from teleop.outputs import (
    FIGURE_FORMATS,
    SCREENSHOT_FORMATS,
    OutputError,
    check_writable,
    check_writable_folder,
)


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


def test_a_figure_in_a_format_its_writer_lacks_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(
        OutputError, match=r"cannot write the figure as \.xyz .*use .*\.pdf, .*\.png"
    ):
        check_writable(tmp_path / "c.xyz", "figure", FIGURE_FORMATS)
    with pytest.raises(OutputError, match=r"as \.pdf .*use \.jpeg, \.jpg, \.png"):
        check_writable(tmp_path / "s.pdf", "screenshot", SCREENSHOT_FORMATS)
    for ok in ("c.png", "c.PDF", "c.svg", "c"):  # any case; no suffix: the writer's default
        assert check_writable(tmp_path / ok, "figure", FIGURE_FORMATS) == tmp_path / ok
    assert check_writable(tmp_path / "any.xyz") == tmp_path / "any.xyz"  # no formats given
