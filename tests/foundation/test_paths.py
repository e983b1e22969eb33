"""The output rules and the writer's failures: names confined to their folder and within the
file system's limits, and a failed write that leaves nothing behind."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from support import read_only_folder

from quadsim.foundation import storage
from quadsim.foundation.paths import (
    TEMP_NAME_ROOM,
    StorageError,
    check_name,
    check_output_files,
    check_output_folder,
    name_problems,
    write_error,
)
from quadsim.foundation.storage import FolderLock, atomic_write, publish_folder, write_text

NAME_MAX = os.pathconf("/tmp", "PC_NAME_MAX")


# -- names -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("", "is empty"),
        ("   ", "is empty"),
        ("../x", "is a path"),
        ("/etc/passwd", "is a path"),
        ("a/b", "is a path"),
        ("..", "names a folder"),
        (".", "names a folder"),
        ("a\0b", "NUL"),
        ("line\nbreak", "control character"),
        ("n" * 300, "exceeds the file system's limit"),
        ("é" * 120, "240 bytes"),  # 120 characters, 240 bytes in UTF-8: bytes count
    ],
)
def test_names_that_are_refused(name, problem, tmp_path):
    problems = name_problems(name, "--name", tmp_path)
    assert problems and any(problem in p.problem for p in problems), problems
    assert all("a single name" in p.allowed for p in problems)
    with pytest.raises(StorageError):
        check_name(name, "--name", tmp_path)


@pytest.mark.parametrize("name", ["study", "paper_fig-3.v2", "n" * (NAME_MAX - TEMP_NAME_ROOM)])
def test_names_that_are_allowed(name, tmp_path):
    assert name_problems(name, "--name", tmp_path) == []


def test_the_limit_leaves_room_for_temporary_names(tmp_path):
    """The longest allowed name, with atomic_write's temporary suffix, can be created."""
    name = "n" * (NAME_MAX - TEMP_NAME_ROOM)
    write_text("x", tmp_path / name)
    assert (tmp_path / name).read_text() == "x"
    assert name_problems(name + "n", "--name", tmp_path)


def test_a_suffix_still_to_come_counts(tmp_path):
    name = "n" * (NAME_MAX - TEMP_NAME_ROOM - 5)
    assert name_problems(name, "--name", tmp_path, suffix=5) == []
    assert name_problems(name, "--name", tmp_path, suffix=6)


# -- folders -----------------------------------------------------------------------------------


def test_a_folder_that_exists_or_can_be_made_is_accepted(tmp_path):
    assert check_output_folder(tmp_path) == tmp_path
    assert check_output_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()  # checking makes nothing


def test_relative_folders_are_checked_from_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert check_output_folder("results") == Path("results")
    Path("f").write_text("")
    with pytest.raises(StorageError, match="is inside f, which exists and is not a folder"):
        check_output_folder("f/results")


def test_a_dangling_symlink_blocks_like_a_file(tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(StorageError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "link")


def test_a_nul_in_the_path_is_one_message(tmp_path):
    with pytest.raises(StorageError, match="contains a NUL character"):
        check_output_folder(str(tmp_path) + "/a\0b")


def test_too_long_components_are_named_not_a_traceback(tmp_path):
    out = tmp_path / ("a" * 300) / "b" / ("c" * 260)
    with pytest.raises(StorageError) as info:
        check_output_folder(out)
    text = str(info.value)
    assert text.count("bytes per name") == 2 and "300 bytes" in text and "260 bytes" in text


def test_a_folder_a_command_makes_inside_out_is_checked(tmp_path):
    (tmp_path / "sweep-0123456789").write_text("")
    with pytest.raises(StorageError, match="sweep-0123456789 exists and is not a folder"):
        check_output_folder(tmp_path, names=["sweep-0123456789"])
    with pytest.raises(StorageError, match="is a path"):
        check_output_folder(tmp_path, names=["../escape"])


def test_a_read_only_folder(tmp_path):
    with read_only_folder(tmp_path / "locked") as locked:
        with pytest.raises(StorageError, match=f"{locked} is not writable"):
            check_output_folder(locked / "out")
        with pytest.raises(StorageError, match="not writable"):
            with FolderLock(locked / "sweep"):
                pass


# -- files -------------------------------------------------------------------------------------


def test_existing_files_are_listed_and_kept(tmp_path):
    for name in ("a.png", "b.png"):
        (tmp_path / name).write_text("mine")
    with pytest.raises(StorageError) as info:
        check_output_files(tmp_path, ["a.png", "b.png", "c.png"], how_to_replace="--overwrite")
    text = str(info.value)
    assert "a.png, " in text and "b.png exist already" in text and "remove them" in text
    assert "pass --overwrite to replace them" in text
    assert check_output_files(tmp_path, ["a.png"], replace=True) == [tmp_path / "a.png"]
    (tmp_path / "d.png").mkdir()
    with pytest.raises(StorageError, match="d.png is a folder"):
        check_output_files(tmp_path, ["d.png"], replace=True)


# -- writing -----------------------------------------------------------------------------------


def _no_space(tmp: Path) -> None:
    tmp.write_bytes(b"half of it")
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "manifest.json"
    path.write_text("the complete old manifest")
    with pytest.raises(StorageError) as info:
        atomic_write(path, _no_space)
    assert path.read_text() == "the complete old manifest"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json"]
    assert str(info.value).startswith(f"{path}: cannot write")
    assert "No space left on device: the disk is full" in str(info.value)


def test_a_failed_write_removes_the_folders_it_made(tmp_path):
    with pytest.raises(StorageError):
        atomic_write(tmp_path / "a" / "b" / "c.txt", _no_space)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_while_writing_removes_the_temporary(tmp_path):
    def interrupted(tmp: Path) -> None:
        tmp.write_bytes(b"part")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "x.parquet", interrupted)
    assert list(tmp_path.iterdir()) == []


def test_a_new_file_never_replaces_one_that_appeared_meanwhile(tmp_path):
    path = tmp_path / "report.html"

    def racing(tmp: Path) -> None:
        tmp.write_text("quadsim's report")
        path.write_text("someone else's file")  # created while quadsim writes

    with pytest.raises(StorageError, match="exists already"):
        atomic_write(path, racing, replace=False)
    assert path.read_text() == "someone else's file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


@pytest.mark.parametrize("taken", [False, True])
def test_without_hard_links_a_new_file_still_never_replaces(taken, tmp_path, monkeypatch):
    def no_links(*args, **kwargs):
        raise OSError(errno.EPERM, "hard links not supported")

    monkeypatch.setattr(storage.os, "link", no_links)
    path = tmp_path / "report.html"
    if taken:
        path.write_text("someone else's file")
        with pytest.raises(StorageError, match="exists already"):
            write_text("quadsim's report", path, replace=False)
        assert path.read_text() == "someone else's file"
    else:
        write_text("quadsim's report", path, replace=False)
        assert path.read_text() == "quadsim's report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


@pytest.mark.parametrize(
    ("number", "fragment"),
    [
        (errno.ENOSPC, "the disk is full"),
        (errno.EDQUOT, "quota"),
        (errno.EFBIG, "file-size limit"),
        (errno.EACCES, "not writable"),
        (errno.EROFS, "not writable"),
        (errno.ENAMETOOLONG, "too long"),
        (errno.EIO, "could not be written"),
    ],
)
def test_write_errors_say_what_to_do(number, fragment):
    error = write_error(Path("out/x"), OSError(number, os.strerror(number)))
    assert fragment in str(error) and str(error).startswith("out/x: cannot write")


def test_pyarrow_errors_carry_their_errno_in_the_message():
    exc = OSError("Error writing bytes to file. Detail: [errno 28] No space left on device")
    assert "the disk is full" in str(write_error(Path("x.parquet"), exc))


def test_a_result_folder_that_cannot_be_filled_leaves_nothing(tmp_path):
    final = tmp_path / "out" / "run-0123456789"

    def fill(folder: Path) -> None:
        atomic_write(folder / "summary.parquet", _no_space)

    with pytest.raises(StorageError) as info:
        publish_folder(final, fill)
    assert str(info.value).startswith(f"{final / 'summary.parquet'}: cannot write")
    assert list(tmp_path.iterdir()) == []  # no partial folder, and no empty out/
