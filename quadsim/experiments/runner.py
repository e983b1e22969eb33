"""The one lifecycle of a resumable job folder: sweeps, tuning runs and tuning studies.

Every resumable job writes into a folder of its own (``OUT/<name>-<hash>/``) and can be killed
at any moment and re-run to resume. What that takes is the same for every kind of job, so it
is written once, here (:func:`open_job`):

1. **Where it runs** is opened first (:func:`quadsim.experiments.launch.open_launcher`): a Dask
   scheduler that does not answer is refused before the folder is even made.
2. **One process at a time**: the folder's lock (:class:`~quadsim.foundation.storage.FolderLock`,
   a context manager held until the job ends, however it ends); a second process is refused,
   not queued (once the first finishes, re-running resumes with nothing lost).
3. **The manifest** (``manifest.json``) is read and checked: it must be a JSON object of this
   kind of job in a format this quadsim reads (``"format": "quadsim-<kind>/1"``; a manifest
   written before the field existed is read by its ``kind``), with the keys the job needs. A
   damaged one (empty, truncated, not an object, another kind, a newer format, keys missing)
   is an input error naming the folder and what to do, never a traceback.
4. **The ``--set`` items** applied to the base scenario must have the effect of the stored
   ones (a refusal names both); then **the fingerprint** of what the job computes (the expanded
   points, the members, the spec) must equal the stored one: resuming into a folder of another
   job would mix results.
5. **Recorded options** (those that change what is computed or written: time series,
   decimation, the batch split of a tuning run) must equal the stored ones; a refusal names the
   option and both values.
6. **Temporaries** that a killed run left (:func:`~quadsim.foundation.storage.atomic_write`'s
   ``.<name>.<random>.tmp``) are removed, by the lock holder only: no other process writes
   there then, so every such file is abandoned.

Then the job runs (its chunks on the launcher, :meth:`Job.results`) and saves its manifest with
:meth:`Job.save`. What differs between kinds is data (:class:`JobKind`): the lock file's name,
the files written, the keys a manifest needs and how a changed option is explained.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..foundation.errors import FieldProblem, InputError
from ..foundation.files import read_bytes
from ..foundation.storage import (
    FolderLock,
    FolderLockedError,
    make_folder,
    remove_abandoned_temps,
    write_json,
)
from ..schema.overrides import Override, describe, effects
from .launch import Launcher, LaunchSpec, open_launcher

__all__ = ["FORMAT_VERSION", "MANIFEST", "Job", "JobKind", "manifest_format", "open_job"]

#: Version of the manifest format this quadsim writes and reads (``quadsim-<kind>/1``).
FORMAT_VERSION = 1

#: The manifest's file name in a job folder.
MANIFEST = "manifest.json"

#: Largest manifest read [bytes]. A manifest is quadsim's own file, not one a user writes, and
#: a sweep's lists every point of every chunk: about 16 bytes a point, 16 MB at the largest
#: sweep (:data:`quadsim.experiments.values.MAX_POINTS`), above the reader's cap for user files.
MANIFEST_LIMIT = 256 * 2**20

_FORMAT = re.compile(r"^quadsim-([a-z_]+)/(\d+)$")

#: What the ``kind`` of a quadsim manifest is called in a message.
_NOUNS = {
    "sweep": "sweep",
    "tune": "tuning run",
    "study": "tuning study",
    "tune_study": "tuning study",
    "run": "run (quadsim run)",
}


def _changed(key: str, before: Any, now: Any) -> FieldProblem:
    """The default explanation of a recorded option that changed."""
    return FieldProblem(
        f"--{key.replace('_', '-')}",
        f"this job was started with {before}, now {now}",
        f"the first run's value ({before})",
    )


@dataclass(frozen=True)
class JobKind:
    """What one kind of resumable job needs of the shared lifecycle.

    Attributes
    ----------
    name : str
        The manifest's ``kind`` and the ``<kind>`` of its format (``sweep``, ``tune``, ...).
    noun : str
        The job in a message ("sweep", "tuning run").
    unit : str
        What the job computes in pieces ("chunk", "batch"), for the message to a second process.
    lock_file : str
        Lock file in the folder.
    written : str
        Regular expression of the file names written with ``atomic_write`` (their temporaries
        are removed on resume).
    subfolders : tuple of str
        Glob patterns of the subfolders holding such files.
    error : type of InputError
        Raised for every refusal (the command line exits 2 on it).
    required : mapping of str to type
        Keys every manifest of this kind holds, with their JSON type.
    legacy_kinds : tuple of str
        Other ``kind`` values that manifests of this kind had before the format field.
    elsewhere : str
        How to start afresh beside the folder ("another --out or --name").
    option_problem : callable
        ``option_problem(key, before, now)``: the refusal of a changed recorded option.
    legacy_options : callable, optional
        ``legacy_options(folder)``: the options a manifest that recorded none implies.
    option_defaults : mapping
        The value a recorded option had before it was recorded (a key missing in an older
        manifest is compared against it); options neither recorded nor here are not checked.
    check : callable, optional
        ``check(manifest)``: a problem of the kind's own structure, or None.
    """

    name: str
    noun: str
    unit: str
    lock_file: str
    written: str
    subfolders: tuple[str, ...]
    error: type[InputError]
    required: Mapping[str, type] = field(default_factory=dict)
    legacy_kinds: tuple[str, ...] = ()
    elsewhere: str = "another --out or --name"
    option_problem: Callable[[str, Any, Any], FieldProblem] = _changed
    legacy_options: Callable[[Path], dict[str, Any]] | None = None
    option_defaults: Mapping[str, Any] = field(default_factory=dict)
    check: Callable[[dict[str, Any]], str | None] | None = None

    @property
    def format(self) -> str:
        """The manifest format this quadsim writes for this kind."""
        return manifest_format(self.name)

    def refuse(self, folder: Path, problems: list[FieldProblem]) -> InputError:
        return self.error(str(folder), problems)


def manifest_format(kind: str, version: int = FORMAT_VERSION) -> str:
    """``quadsim-<kind>/<version>``: the ``format`` field of a job manifest."""
    return f"quadsim-{kind}/{version}"


@dataclass
class Job:
    """An open job folder, locked by this process (see :func:`open_job`).

    Attributes
    ----------
    kind : JobKind
    folder : Path
    stored : dict or None
        The checked manifest found in the folder (None for a new job); its ``options`` are
        this call's (equal to the recorded ones, or recorded now for an older manifest).
    freed : int
        Bytes of temporary files a killed run had left, removed on opening [bytes].
    launcher : Launcher
        Where the job's pieces run.
    """

    kind: JobKind
    folder: Path
    stored: dict[str, Any] | None
    freed: int
    launcher: Launcher

    def save(self, manifest: dict[str, Any]) -> None:
        """Write ``manifest`` (atomically), stamped with this kind and format."""
        manifest["kind"] = self.kind.name
        manifest["format"] = self.kind.format
        write_json(manifest, self.folder / MANIFEST)

    def results(self, fn, jobs, progress=None):
        """The launcher's :meth:`~quadsim.experiments.launch.Launcher.results`."""
        return self.launcher.results(fn, jobs, progress)


@contextmanager
def open_job(
    kind: JobKind,
    folder: Path,
    *,
    fingerprint: str,
    options: dict[str, Any],
    overrides: Sequence[Override] = (),
    launch: LaunchSpec | Launcher | None = None,
) -> Iterator[Job]:
    """Open (or resume) the job folder ``folder``: launcher, lock, manifest, temporaries.

    Parameters
    ----------
    kind : JobKind
    folder : Path
        Made if missing.
    fingerprint : str
        Of what the job computes; a stored manifest must hold the same.
    options : dict
        The recorded options of this call; a stored manifest must hold the same.
    overrides : sequence of Override
        The ``--set`` items applied to the job's base scenario; a stored manifest must hold
        items of the same effect (checked before the fingerprint, which they change too, so
        the refusal names ``--set`` rather than a hash).
    launch : LaunchSpec or Launcher, optional
        Where the job's pieces run (default: this process). A launcher given open is used and
        left open (a study shares one among its tuning runs); one made from a spec is closed
        when the job ends.

    Yields
    ------
    Job

    Raises
    ------
    InputError
        Of ``kind.error``: another process holds the folder, the manifest is damaged or of
        another job, the fingerprint or a recorded option differs; or a
        :class:`~quadsim.experiments.launch.LaunchError` for an executor that cannot be used.
    """
    with ExitStack() as stack:
        if isinstance(launch, Launcher):
            launcher = launch
        else:
            launcher = stack.enter_context(open_launcher(launch or LaunchSpec()))
        make_folder(folder)
        try:
            stack.enter_context(FolderLock(folder, kind.lock_file))
        except FolderLockedError as exc:
            raise kind.refuse(
                folder,
                [
                    FieldProblem(
                        "lock",
                        f"another process is running this {kind.noun} now ({exc.holder}); two "
                        f"at once would both compute every {kind.unit}",
                        "wait for it to finish (re-running then resumes: nothing is lost), or "
                        "use another --out",
                    )
                ],
            ) from None
        stored = read_manifest(kind, folder)
        if stored is not None:
            _check_overrides(kind, folder, stored, overrides)
            _check_fingerprint(kind, folder, stored, fingerprint)
            _check_options(kind, folder, stored, options)
            stored["options"] = dict(options)
        # This process holds the lock, so every temporary file of ours in the folder is one that
        # a killed run left.
        freed = remove_abandoned_temps(folder, kind.written, list(kind.subfolders))
        try:
            yield Job(kind, folder, stored, freed, launcher)
        except BaseException:
            # However the job ends early (Ctrl-C, SIGTERM, an error), none of its temporaries
            # outlives it, even one a signal caught between its creation and its removal: the
            # lock is still held, so every temporary of the job's files here is this process's.
            remove_abandoned_temps(folder, kind.written, list(kind.subfolders))
            raise


def read_manifest(kind: JobKind, folder: Path) -> dict[str, Any] | None:
    """The manifest of ``folder`` if there is one, checked to be a sound manifest of ``kind``.

    Raises
    ------
    InputError
        Of ``kind.error``, naming the folder, what is wrong with the manifest and what to do.
    """
    path = folder / MANIFEST
    if not path.exists():
        return None

    def damaged(problem: str, fix: str = "") -> InputError:
        allowed = f"remove the folder (its results are lost) or choose {kind.elsewhere}"
        return kind.refuse(
            folder,
            [
                FieldProblem(
                    MANIFEST,
                    f"{problem}; this folder cannot be resumed as a {kind.noun}",
                    f"{fix}, or {allowed}" if fix else allowed,
                )
            ],
        )

    try:
        raw = read_bytes(path, kind.error, "JSON", limit=MANIFEST_LIMIT)
    except InputError as exc:
        raise damaged("; ".join(p.problem for p in exc.problems)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise damaged(
            f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    if not text.strip():
        raise damaged("is empty")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise damaged(
            f"is not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}): "
            "truncated or edited"
        ) from None
    except RecursionError:
        raise damaged("is nested too deeply to be a manifest") from None
    if not isinstance(data, dict):
        raise damaged(f"holds a JSON {_json_type(data)}, not a manifest (a JSON object)")
    fmt = data.get("format")
    if fmt is None:  # written before the format field: known by its kind
        found = data.get("kind")
        if found not in (kind.name, *kind.legacy_kinds):
            raise damaged(_foreign(found))
    else:
        match = _FORMAT.match(fmt) if isinstance(fmt, str) else None
        if match is None:
            raise damaged(f"has the unknown format {fmt!r}, not {kind.format!r}")
        found, version = match.group(1), int(match.group(2))
        if found not in (kind.name, *kind.legacy_kinds):
            raise damaged(_foreign(found) + f" (format {fmt})")
        if version > FORMAT_VERSION:
            raise damaged(
                f"was written by a newer quadsim (format {fmt}; this one reads {kind.format})",
                "resume it with that newer quadsim",
            )
        if version < 1:
            raise damaged(f"has the unknown format {fmt!r}, not {kind.format!r}")
    missing = [key for key in kind.required if key not in data]
    if missing:
        raise damaged(f"lacks {', '.join(missing)}")
    for key, expected in kind.required.items():
        value = data[key]
        if not isinstance(value, expected) or (isinstance(value, bool) and expected is not bool):
            raise damaged(
                f"has {key} as a JSON {_json_type(data[key])}, not a {_json_name(expected)}"
            )
    overrides = data.get("overrides", [])
    if not isinstance(overrides, list) or not all(
        isinstance(o, dict) and {"set", "addresses", "value"} <= set(o) for o in overrides
    ):
        raise damaged("has overrides that are not the --set items quadsim records")
    problem = kind.check(data) if kind.check is not None else None
    if problem:
        raise damaged(problem)
    return data


def _json_type(value: Any) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean", type(None): "null"}
    return names.get(type(value), "number")


def _json_name(expected: type) -> str:
    return {dict: "object", list: "array", str: "string", bool: "boolean"}.get(expected, "number")


def _foreign(found: Any) -> str:
    if isinstance(found, str) and found in _NOUNS:
        return f"is the manifest of a {_NOUNS[found]}"
    return "is not a quadsim manifest (it names no quadsim kind of job)"


def _check_overrides(
    kind: JobKind, folder: Path, stored: dict, overrides: Sequence[Override]
) -> None:
    before = stored.get("overrides", [])
    if effects(before) != effects(overrides):
        raise kind.refuse(
            folder,
            [
                FieldProblem(
                    "--set",
                    f"this {kind.noun} was started with {describe(before)}, now "
                    f"{describe(overrides)}; resuming would mix results of both",
                    f"the first run's ({describe(before)}), or {kind.elsewhere}",
                )
            ],
        )


def _check_fingerprint(kind: JobKind, folder: Path, stored: dict, fingerprint: str) -> None:
    before = stored.get("fingerprint")
    if before is None and "fingerprint" not in kind.required:
        return  # a kind that recorded none before the format field (an older study)
    if before != fingerprint:
        raise kind.refuse(
            folder,
            [
                FieldProblem(
                    "fingerprint",
                    f"this folder holds a {kind.noun} with fingerprint {before}, but the spec "
                    f"now gives {fingerprint}: the scenario, a preset or the spec changed "
                    "since it was started. Refusing to mix results",
                    f"remove the folder or choose {kind.elsewhere}",
                )
            ],
        )


def _check_options(kind: JobKind, folder: Path, stored: dict, options: dict[str, Any]) -> None:
    recorded = stored.get("options")
    if not isinstance(recorded, dict):
        recorded = kind.legacy_options(folder) if kind.legacy_options is not None else {}
    problems = []
    for key, now in options.items():
        if key in recorded:
            before = recorded[key]
        elif key in kind.option_defaults:
            before = kind.option_defaults[key]
        else:
            continue
        if before != now:
            problems.append(kind.option_problem(key, before, now))
    if problems:
        raise kind.refuse(folder, problems)
