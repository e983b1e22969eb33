"""Where quadsim may write: the rules of output paths, checked before any work, and the
errors of writing.

Every command checks its outputs with these before it simulates, loads or draws anything
(:func:`check_output_folder` for the folders a command creates, :func:`check_output_files`
for the files it writes directly: figures, a report, a baseline), and every writer of
:mod:`quadsim.foundation.storage` turns an ``OSError`` into :func:`write_error`'s message.
The rules:

* a name quadsim creates is one name inside its folder (no ``/``, ``..``, NUL or control
  characters) and fits the file system's NAME_MAX together with its temporary suffix; a path
  fits PATH_MAX together with what quadsim writes below it;
* the folder (or its nearest existing ancestor) is a folder, writable, on a disk that is not
  full; nothing on the way to it is a file;
* a file that exists is never overwritten unless the command is asked to replace it.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from collections.abc import Sequence
from pathlib import Path

from .errors import FieldProblem, InputError

__all__ = [
    "INNER_PATH_ROOM",
    "MIN_FREE_BYTES",
    "TEMP_NAME_ROOM",
    "StorageError",
    "check_name",
    "check_output_files",
    "check_output_folder",
    "name_problems",
    "write_error",
]


class StorageError(InputError):
    """A path quadsim may not or cannot write: the path, what is wrong, and the fix."""

    heading = "cannot write"


#: Bytes a temporary name adds to the name it stands for: :func:`atomic_write` writes
#: ``.<name>.<8 characters>.tmp`` (14 more), :func:`publish_folder` ``.<name>.<8>.partial`` (18).
TEMP_NAME_ROOM = 18

#: Bytes left below a folder quadsim creates for the paths inside it. The deepest is a sweep's
#: ``/timeseries/controller=<name>/.chunk-00000.parquet.<8>.tmp``: 57 bytes and a controller
#: name of at most 64 (121 in all); 160 holds that with room to spare.
INNER_PATH_ROOM = 160

#: Free space below which a disk counts as full before any work starts [bytes]. Any result
#: folder needs more than this (a run's summary alone is tens of kB); it catches a disk that
#: is full already, before minutes of simulation. A disk that fills while writing is caught
#: by the writers (:func:`write_error`).
MIN_FREE_BYTES = 1 << 20

#: Used where the file system does not say (``os.pathconf`` fails): Linux's values.
_DEFAULT_NAME_MAX, _DEFAULT_PATH_MAX = 255, 4096

#: Errors that mean the disk is full: no space, a quota, or a file-size limit (RLIMIT_FSIZE).
_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
#: Errors that mean writing is not allowed.
_DENIED = {errno.EACCES, errno.EPERM, errno.EROFS}


def _limits(folder: Path) -> tuple[int, int]:
    """The file system's NAME_MAX and PATH_MAX [bytes] at an existing ``folder``."""
    try:
        return os.pathconf(folder, "PC_NAME_MAX"), os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError):
        return _DEFAULT_NAME_MAX, _DEFAULT_PATH_MAX


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # e.g. a name too long to look up
        return False


def _size(text: str) -> int:
    return len(os.fsencode(text))


def _shown(text: str, limit: int = 60) -> str:
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def _error_number(exc: OSError) -> int | None:
    """The errno of an OSError; pyarrow's errors carry it in the message (``[errno 28] ...``)."""
    if exc.errno is not None:
        return exc.errno
    found = re.search(r"\[errno (\d+)\]", str(exc), re.IGNORECASE)
    return int(found.group(1)) if found else None


def write_error(path: str | Path, exc: OSError, option: str = "--out") -> StorageError:
    """The :class:`StorageError` of an ``OSError`` raised while writing ``path``.

    A full disk (ENOSPC), a quota (EDQUOT) and a file-size limit (EFBIG) say to free space;
    a refusal (EACCES, EPERM, EROFS) to choose a writable folder. Every writer of
    :mod:`quadsim.foundation.storage` removes its temporary before raising it, so nothing is
    left half-written, and what a command completed before (sweep chunks, tuning batches)
    stays valid for a resume.
    """
    number = _error_number(exc)
    reason = exc.strerror or str(exc).strip().splitlines()[0] or type(exc).__name__
    if number in _FULL:
        problem = FieldProblem(
            "disk",
            f"{reason}: the disk is full, or a quota or file-size limit was reached; "
            "nothing was left half-written",
            f"free some space (or choose another {option}) and run the same command again: "
            "a sweep or tuning run resumes from what it completed",
        )
    elif number in _DENIED:
        problem = FieldProblem(
            option, f"not writable ({reason})", "a folder you may write in, or fix its permissions"
        )
    elif number == errno.ENAMETOOLONG:
        problem = FieldProblem(option, f"a name is too long ({reason})", "shorter names")
    elif number in (errno.ENOTDIR, errno.EEXIST):
        problem = FieldProblem(
            option, f"part of the path is a file, not a folder ({reason})", "a path of folders"
        )
    else:
        problem = FieldProblem(option, f"could not be written ({reason})", "another folder")
    return StorageError(str(path), [problem])


def name_problems(
    name: str, option: str, folder: Path | None = None, suffix: int = 0
) -> list[FieldProblem]:
    """What is wrong with ``name`` as one file or folder name quadsim creates in ``folder``.

    The rule: a single name, confined to its folder: not empty, no ``/`` (so no absolute
    path and no sub-folder), not ``.`` or ``..``, no NUL or other control character, and short
    enough that its temporary name (:data:`TEMP_NAME_ROOM` more bytes) fits the file
    system's NAME_MAX (255 bytes on Linux; asked of ``folder`` where it exists). ``suffix``
    bytes are still to be appended to the name (e.g. ``-<hash>`` of a sweep folder).
    """
    name_max = _limits(folder)[0] if folder is not None and _is_dir(folder) else _DEFAULT_NAME_MAX
    longest = name_max - TEMP_NAME_ROOM - suffix
    rule = f"a single name: no '/', not '.' or '..', no control characters, at most {longest} bytes"
    problems = []
    if not name.strip():
        problems.append("is empty")
    if "/" in name or (os.altsep and os.altsep in name):
        problems.append(f"{_shown(name)} is a path ('/'): names stay inside the output folder")
    elif name in (".", ".."):
        problems.append(f"{name!r} names a folder, not a file inside it")
    if "\0" in name:
        problems.append("contains a NUL character")
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        problems.append("contains a control character")
    if _size(name) > longest:
        problems.append(
            f"{_shown(name)} is {_size(name)} bytes; with the up to {name_max - longest} bytes "
            "quadsim adds (a hash, a temporary suffix) it exceeds the file system's limit of "
            f"{name_max} bytes per name"
        )
    return [FieldProblem(option, problem, rule) for problem in problems]


def check_name(name: str, option: str, folder: Path | None = None) -> str:
    """Refuse ``name`` unless it is one name confined to its folder (:func:`name_problems`).

    Raises
    ------
    StorageError
    """
    problems = name_problems(name, option, folder)
    if problems:
        raise StorageError(_shown(name, 80) if len(name) > 80 else name, problems)
    return name


def _nearest_existing(path: Path) -> tuple[Path | None, str]:
    """The nearest existing ``path`` or ancestor (a symlink counts: it blocks mkdir), or
    None and the reason it cannot be reached."""
    for candidate in (path, *path.parents):
        try:
            os.lstat(candidate)
        except (FileNotFoundError, NotADirectoryError):
            continue  # a missing folder, or one below a file (found further up)
        except OSError as exc:
            if exc.errno == errno.ENAMETOOLONG:
                continue  # reported by the length checks
            return None, f"cannot be reached ({exc.strerror})"
        return candidate, ""
    return Path("."), ""


def _folder_problems(
    out: Path, option: str, names: Sequence[str] = (), suffix: int = 0
) -> list[FieldProblem]:
    """Problems of ``out`` as a folder quadsim creates ``names`` in (see check_output_folder)."""
    text = os.fspath(out)
    if "\0" in text:
        return [FieldProblem(option, "contains a NUL character", "a path without NUL")]
    existing, unreachable = _nearest_existing(out)
    if existing is None:
        return [FieldProblem(option, unreachable, "a folder you may write in")]
    if not existing.is_dir():
        where = "exists" if existing == out else f"is inside {existing}, which exists"
        return [
            FieldProblem(
                option,
                f"{where} and is not a folder",
                "a folder (created if missing); choose another",
            )
        ]
    problems = []
    name_max, path_max = _limits(existing)
    for part in out.parts[len(existing.parts) :]:
        if _size(part) > name_max:
            problems.append(
                FieldProblem(
                    option,
                    f"the name {_shown(part)} is {_size(part)} bytes; the file system allows "
                    f"{name_max} bytes per name",
                    "shorter folder names",
                )
            )
    for name in names:
        problems += name_problems(name, option, existing, suffix)
        try:
            blocker = (out / name).is_dir() is False and (out / name).exists()
        except OSError:
            blocker = False
        if blocker:
            problems.append(
                FieldProblem(option, f"{out / name} exists and is not a folder", "remove it")
            )
    longest = max((_size(n) + suffix for n in names), default=0) + TEMP_NAME_ROOM
    total = _size(os.path.abspath(text)) + 1 + longest + INNER_PATH_ROOM
    if total > path_max:
        problems.append(
            FieldProblem(
                option,
                f"the path is {_size(os.path.abspath(text))} bytes long; with the files quadsim "
                f"writes inside it, paths would exceed the file system's limit of {path_max}",
                "a shorter path",
            )
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        problems.append(
            FieldProblem(option, f"{existing} is not writable", "a folder you may write in")
        )
    else:
        try:
            free = shutil.disk_usage(existing).free
        except OSError:
            free = MIN_FREE_BYTES
        if free < MIN_FREE_BYTES:
            problems.append(
                FieldProblem(
                    option,
                    f"the disk holding {existing} is full ({free} bytes free)",
                    f"free some space, or choose another {option}",
                )
            )
    return problems


def check_output_folder(
    out: str | Path, option: str = "--out", names: Sequence[str] = (), suffix: int = 0
) -> Path:
    """Check, before any work, that results can be written to the folder ``out``.

    ``out`` may exist (as a folder) or not (its nearest existing ancestor must be a folder
    quadsim may write in). Checking first means a bad ``--out`` costs no simulation time.

    Parameters
    ----------
    out : path
        The output folder.
    option : str
        The option that named it, for the message.
    names : sequence of str
        Folders the command will create directly in ``out`` (a run's, a sweep's folder): each
        must be one name (:func:`name_problems`) and, if it exists, a folder.
    suffix : int
        Bytes each of ``names`` still gets appended (e.g. ``-<hash>``) [bytes].

    Raises
    ------
    StorageError
        Naming ``out`` and ``option`` when ``out`` or an ancestor is a file, the folder that
        would hold the results is not writable or its disk is full, a name is longer than the
        file system's NAME_MAX or the path than its PATH_MAX.
    """
    out = Path(out)
    problems = _folder_problems(out, option, names, suffix)
    if problems:
        raise StorageError(os.fspath(out).replace("\0", "\\0"), problems)
    return out


def check_output_files(
    folder: str | Path,
    names: Sequence[str],
    option: str = "--out",
    *,
    replace: bool = False,
    how_to_replace: str = "",
) -> list[Path]:
    """Check, before any work, that the files ``names`` may be written into ``folder``.

    Every name must be one name confined to ``folder`` (:func:`name_problems`), and none may
    exist already unless ``replace`` (quadsim never overwrites a file it did not write for
    this very job); ``folder`` must be usable as in :func:`check_output_folder`.

    Parameters
    ----------
    how_to_replace : str
        The option that allows replacing (e.g. ``--overwrite``), named in the message.

    Returns
    -------
    list of Path
        ``folder / name`` for each name.

    Raises
    ------
    StorageError
    """
    folder = Path(folder)
    problems = _folder_problems(folder, option)
    paths = [folder / name for name in names]
    for name in dict.fromkeys(names):
        problems += name_problems(name, option, folder)
    if not problems:
        taken, folders = [], []
        for path in paths:
            try:
                if path.is_dir():
                    folders.append(path)
                elif path.exists() or path.is_symlink():
                    taken.append(path)
            except OSError:
                continue
        for path in folders:
            problems.append(FieldProblem(option, f"{path} is a folder", "a file name"))
        if taken and not replace:
            shown = ", ".join(str(p) for p in taken[:5])
            if len(taken) > 5:
                shown += f" and {len(taken) - 5} more"
            them = "it" if len(taken) == 1 else "them"
            fix = f"remove {them}, or choose another name or folder"
            if how_to_replace:
                fix += f", or pass {how_to_replace} to replace {them}"
            problems.append(
                FieldProblem(
                    option,
                    f"{shown} exist{'s' if len(taken) == 1 else ''} already; quadsim never "
                    "overwrites a file it did not write for this job",
                    fix,
                )
            )
    if problems:
        where = paths[0] if len(paths) == 1 else folder
        raise StorageError(str(where), problems)
    return paths
