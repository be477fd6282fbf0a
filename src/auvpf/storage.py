"""Safe writes: atomic files, staged output folders, run locks and fault-injection points.

Everything auvpf writes goes through this module, with these promises
(docs/reliability.md):

* a file is written to a temporary name beside it, flushed, ``fsync``'ed and moved
  into place with ``os.replace`` (:func:`atomic_write`); a failed write removes its
  temporary file, so a full disk leaves nothing behind;
* an output folder is checked before any computing (:func:`check_output`): an
  existing non-empty folder is refused unless ``overwrite``; with ``overwrite``
  only the files the command writes are replaced, each by an atomic rename from a
  staging folder (:func:`staged_output`); nothing else in the folder is touched,
  and nothing is ever deleted that the command did not write;
* a run folder has one writer at a time (:class:`RunLock`): an exclusive lock file
  names the holder's pid and host, a second writer is refused, and the lock of a
  holder that died is taken over with a message.

Fault injection (for the tests): ``AUVPF_FAULT="point=N[,point=N...]"`` makes the
N-th pass through the named :func:`fault_point` kill the process with SIGKILL,
where the write it guards would otherwise go on (after half of the data for a
``*-write`` point, before the rename for a ``*-commit`` point). Unset, a fault
point costs one dictionary lookup. ``AUVPF_HOLD="point=FIFO"`` makes the first pass
through the named :func:`hold_point` wait until another process has written the named
FIFO and closed it: a barrier between processes, in place of a wait on the clock.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "LOCK_NAME",
    "MANIFEST_NAME",
    "OutputError",
    "RunLock",
    "RunLockError",
    "append_command",
    "atomic_write",
    "check_fault_spec",
    "check_file_output",
    "check_name",
    "check_output",
    "describe_os_error",
    "fault_point",
    "fsync_dir",
    "hold_point",
    "invoked_command",
    "pid_alive",
    "read_commands",
    "remove_stale_temporaries",
    "staged_output",
]

#: the lock file of a run folder
LOCK_NAME = ".auvpf.lock"
#: the list of files an output command wrote (relative path -> SHA-256)
MANIFEST_NAME = ".auvpf-output.json"
#: the command lines that wrote a run folder, one a line (appended by each start/resume)
COMMAND_NAME = "command.txt"
#: staging folders end with this; ``.<name>.<pid>.<random>`` + suffix
STAGING_SUFFIX = ".auvpf-staging"
#: temporary files of atomic writes end with this
TMP_SUFFIX = ".tmp"

FAULT_ENV = "AUVPF_FAULT"
_fault_hits: dict[str, int] = {}
#: every fault point's name (``$AUVPF_FAULT`` naming another is refused at the start of
#: every command, :func:`check_fault_spec`); an atomic write with ``fault=F`` has the
#: points ``F-write`` and ``F-commit``
FAULT_POINTS = (
    *(f"{f}-{stage}" for f in ("checkpoint-npz", "checkpoint-json", "checkpoint-prev",
                               "policy-npz", "policy-json", "distill-iteration")
      for stage in ("write", "commit")),
    "chunk", "export", "log-row", "output-swap", "sweep-trial", "validation-row",
)  # fmt: skip
HOLD_ENV = "AUVPF_HOLD"
_held: set[str] = set()
#: every hold point's name (``$AUVPF_HOLD`` naming another is refused like a fault point):
#: ``sweep-trial``, a sweep worker's first trial, claimed, before its training starts
HOLD_POINTS = ("sweep-trial",)


def check_fault_spec() -> None:
    """Refuse a ``$AUVPF_FAULT`` that names an unknown point or a count that is not a
    positive integer, or a ``$AUVPF_HOLD`` that is not ``point=FIFO`` with a known point (it
    would be ignored, and the test that set it would prove nothing)."""
    for item in filter(None, os.environ.get(HOLD_ENV, "").split(",")):
        point, _, fifo = item.strip().partition("=")
        if point not in HOLD_POINTS or not fifo:
            raise ValueError(f"${HOLD_ENV} = {item.strip()!r}: not POINT=FIFO with POINT one "
                             f"of {', '.join(HOLD_POINTS)}")  # fmt: skip
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    for item in spec.split(","):
        point, _, n = item.strip().partition("=")
        if point not in FAULT_POINTS:
            raise ValueError(
                f"${FAULT_ENV} = {spec!r}: {point!r} is not a fault point "
                f"(known: {', '.join(FAULT_POINTS)})"
            )
        if n and not (n.isdigit() and int(n) >= 1):
            raise ValueError(f"${FAULT_ENV} = {spec!r}: {item.strip()!r}: N must be >= 1")


class OutputError(ValueError):
    """An output folder or run folder that cannot (or must not) be written."""


class RunLockError(OutputError):
    """A run folder that another process holds."""


# ---------------------------------------------------------------------------- faults
def fault_point(name: str) -> bool:
    """Whether this pass through ``name`` is the one ``$AUVPF_FAULT`` asks to fail."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return False
    for item in spec.split(","):
        point, _, n = item.strip().partition("=")
        if point == name:
            _fault_hits[name] = _fault_hits.get(name, 0) + 1
            return _fault_hits[name] == int(n or 1)
    return False


def hold_point(name: str) -> None:
    """At the first pass through ``name``, wait until another process has opened the FIFO
    that ``$AUVPF_HOLD`` names for it (``name=FIFO``) for writing and closed it."""
    spec = os.environ.get(HOLD_ENV)
    if not spec or name in _held:
        return
    for item in spec.split(","):
        point, _, fifo = item.strip().partition("=")
        if point == name:
            _held.add(name)
            with open(fifo, "rb") as fh:  # blocks until a writer opens the FIFO ...
                fh.read()  # ... and until it closes it
            return


def crash() -> NoReturn:
    """Die at once, as a kill would (no cleanup, no ``finally``)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)
    raise SystemExit(137)  # pragma: no cover - not reached


# ---------------------------------------------------------------------------- writes
def describe_os_error(exc: OSError) -> str:
    """``cannot write FILE: reason`` for an OSError (the one line the CLI prints)."""
    what = exc.filename or ""
    if isinstance(what, bytes | bytearray):
        what = what.decode(errors="replace")
    reason = exc.strerror or str(exc)
    return f"cannot write {what}: {reason}" if what else f"cannot write: {reason}"


def fsync_dir(folder: str | Path) -> None:
    """``fsync`` a folder, so that a rename inside it survives a crash (where supported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(
    path: str | Path, data: bytes | str, *, sync: bool = True, fault: str | None = None
) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file, fsync, ``os.replace``.

    A failure (a full disk, a read-only folder) removes the temporary file and
    leaves ``path`` as it was. ``fault`` names the fault points ``<fault>-write``
    (killed after half of the data) and ``<fault>-commit`` (killed before the rename).
    """
    path = Path(path)
    blob = data.encode() if isinstance(data, str) else data
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "wb") as fh:
            if fault and fault_point(f"{fault}-write"):
                fh.write(blob[: len(blob) // 2])
                fh.flush()
                os.fsync(fh.fileno())
                crash()
            fh.write(blob)
            fh.flush()
            if sync:
                os.fsync(fh.fileno())
        if fault and fault_point(f"{fault}-commit"):
            crash()
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if sync:
        fsync_dir(path.parent)
    return path


def write_csv_gz(path: str | Path, columns: Any, rows: Any) -> Path:
    """Rows (mappings) as a gzip-compressed CSV written atomically, with the same bytes for
    the same rows (gzip's time stamp 0 and no file name in its header); None is an
    empty cell."""
    import csv
    import gzip
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        writer.writerow(["" if r[c] is None else r[c] for c in columns])
    blob = io.BytesIO()
    with gzip.GzipFile(filename="", fileobj=blob, mode="wb", mtime=0) as gz:
        gz.write(buf.getvalue().encode("utf-8"))
    return atomic_write(path, blob.getvalue())


#: a name that becomes a file name: a plain name, never a path (no ``/``, no ``..``)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def check_name(name: str, what: str = "name") -> str:
    """``name`` if it is a plain file name (``[A-Za-z0-9][A-Za-z0-9._-]*``, at most 100
    characters), else :class:`OutputError` in one line: a name never points elsewhere
    (no ``/``, ``..``, absolute path or empty name)."""
    if not (isinstance(name, str) and len(name) <= 100 and NAME_PATTERN.fullmatch(name)):
        raise OutputError(
            f"{what} {name!r}: expected a plain name (letters, digits, '.', '_', '-', "
            "starting with a letter or digit, at most 100 characters), not a path"
        )
    return name


def check_file_output(
    path: str | Path,
    overwrite: bool = False,
    option: str = "--overwrite",
    make_parent: bool = True,
) -> Path:
    """Refuse an output file before any computing (:class:`OutputError`, one line naming
    it); returns it as a Path.

    Refused: a folder; an existing file unless ``overwrite``; a symbolic link (neither
    followed nor replaced); a folder that does not exist (unless ``make_parent``: the
    command makes it), a file where its folder goes, a folder where no file can be
    created, a name too long for the file system."""
    path = Path(path)
    _check_name_lengths(path)
    if path.is_dir():
        raise OutputError(f"output {path}: is a folder, where this command writes a file")
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputError(f"output {path}: the file exists; pass {option} to replace it")
    if path.is_symlink():
        raise OutputError(
            f"output {path}: is a symbolic link (to {os.readlink(path)}); it is neither "
            "followed nor replaced: remove it or choose another name"
        )
    where = _nearest_existing(path.absolute().parent)
    if not where.is_dir():
        raise OutputError(f"output {path}: {where} is a file, not a folder")
    if make_parent is False and where != path.absolute().parent:
        raise OutputError(f"output {path}: the folder {path.parent} does not exist")
    _probe(path, where)
    return path


def _probe(out: Path, where: Path) -> None:
    """Refuse ``out`` when no file can be created in the folder ``where`` (read-only, no
    permission), or when its name is too long for the file system."""
    try:
        probe = Path(tempfile.mkdtemp(prefix=_staging_name("probe"), suffix=STAGING_SUFFIX,
                                      dir=where))  # fmt: skip
    except OSError as exc:
        raise OutputError(
            f"output {out}: cannot write in {where} ({exc.strerror or exc})"
        ) from None
    probe.rmdir()


#: the longest file name [bytes] (Linux's NAME_MAX, and macOS's)
NAME_MAX = 255


def _check_name_lengths(out: Path) -> None:
    """Refuse a path with a name longer than :data:`NAME_MAX` bytes, or one that is not
    UTF-8 text (which the file system, or the outputs that record the path, would refuse
    only when the command writes, after its computing)."""
    try:  # the outputs record their own path as UTF-8 text (metrics.json, report.md)
        str(out).encode("utf-8")
    except UnicodeEncodeError:
        raise OutputError(
            f"output {str(out)!a}: the name is not UTF-8 text (its bytes were read under "
            "an ASCII locale such as LC_ALL=C); use a UTF-8 locale or an ASCII name"
        ) from None
    for part in out.parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise OutputError(
                f"output {out}: a name in it is {size} bytes long, longer than the "
                f"{NAME_MAX} bytes a file name may have"
            )


def invoked_command() -> str:
    """This process's ``auvpf ...`` command line, shell-quoted (recorded in outputs)."""
    return "auvpf " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def append_command(folder: str | Path, line: str) -> Path:
    """Append one command line to ``folder``'s :data:`COMMAND_NAME` (the run's history)."""
    path = Path(folder) / COMMAND_NAME
    with open(path, "a") as fh:
        fh.write(line + "\n")
    return path


def read_commands(folder: str | Path, up: int = 0) -> list[str]:
    """The command lines of :data:`COMMAND_NAME` in ``folder`` or, when it has none, in
    the nearest of its ``up`` parents that has one; [] when none has."""
    folder = Path(folder)
    for d in [folder, *folder.parents[:up]]:
        if (d / COMMAND_NAME).is_file():
            return (d / COMMAND_NAME).read_text().splitlines()
    return []


def pid_alive(pid: int) -> bool:
    """Whether a process with this id runs on this machine (another user's counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(
    folder: str | Path, recursive: bool = True, tmp_files: tuple[str, ...] = ()
) -> list[Path]:
    """Remove what interrupted auvpf writes left in ``folder``; returns what was removed.

    That is: staging folders (``*.auvpf-staging``) of processes that are no longer
    running, and the temporary files of :func:`atomic_write` (``<name>.tmp``) whose
    ``<name>`` matches one of the ``tmp_files`` patterns (the files auvpf writes
    there). Pass patterns only for a folder this process owns (a locked run folder).
    """
    import fnmatch

    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for root, dirs, files in os.walk(folder):
        for d in list(dirs):
            if d.endswith(STAGING_SUFFIX):
                dirs.remove(d)
                if not _staging_owner_alive(d):
                    shutil.rmtree(Path(root) / d, ignore_errors=True)
                    removed.append(Path(root) / d)
        for f in files:
            base = f[: -len(TMP_SUFFIX)]
            if f.endswith(TMP_SUFFIX) and any(fnmatch.fnmatch(base, p) for p in tmp_files):
                with contextlib.suppress(OSError):
                    (Path(root) / f).unlink()
                    removed.append(Path(root) / f)
        if not recursive:
            break
    return removed


#: the longest part of an output's name that its staging folder's name repeats (so that
#: ``.<name>.<pid>.<random>.auvpf-staging`` fits a file name's 255 bytes)
STAGING_NAME_CHARS = 60


def _staging_name(name: str) -> str:
    return f".{name[:STAGING_NAME_CHARS]}.{os.getpid()}."


def _staging_owner_alive(dirname: str) -> bool:
    # .<name>.<pid>.<random>.auvpf-staging (mkdtemp's random part has no dots)
    parts = dirname[: -len(STAGING_SUFFIX)].split(".")
    return len(parts) >= 3 and parts[-2].isdigit() and pid_alive(int(parts[-2]))


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def make_staging(folder: Path, name: str) -> Path:
    """A new staging folder inside ``folder`` (same file system as its target), with
    the mode a ``mkdir`` gives (``mkdtemp`` makes 0700; an output renamed into place
    then follows the umask, e.g. 0755)."""
    stage = Path(tempfile.mkdtemp(prefix=_staging_name(name), suffix=STAGING_SUFFIX, dir=folder))
    os.chmod(stage, 0o777 & ~_umask())
    return stage


# ---------------------------------------------------------------------------- outputs
def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _visible_entries(folder: Path) -> list[str]:
    return sorted(
        e.name for e in os.scandir(folder)
        if not (e.name.endswith(STAGING_SUFFIX) and not _staging_owner_alive(e.name))
    )  # fmt: skip


def check_output(
    out: str | Path,
    overwrite: bool = False,
    option: str = "--overwrite",
    writes: tuple[str, ...] = (),
) -> Path:
    """Refuse an output folder before any computing; returns it as a Path.

    Refused (:class:`OutputError`, one line naming the folder): a path that exists
    and is not a folder; an existing non-empty folder unless ``overwrite``; a
    folder where no file can be created (read-only, no permission); a dangling symbolic
    link; a name too long for the file system. ``writes`` names what the command writes
    there (``"metrics.json"``, ``"runs/"`` for a folder): a folder where a file goes, a
    file where a folder goes and a symbolic link at any of them are refused too.
    """
    out = Path(out)
    _check_name_lengths(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"output {out}: exists and is not a folder")
    if out.is_dir():
        entries = _visible_entries(out)
        if entries and not overwrite:
            raise OutputError(
                f"output {out}: the folder exists and is not empty (it holds {entries[0]!r}"
                f"{' and more' if len(entries) > 1 else ''}); pass {option} to replace this "
                "command's files in it "
                "(nothing else is touched), or choose another folder"
            )
    if out.is_symlink() and not out.exists():
        raise OutputError(
            f"output {out}: is a symbolic link to {os.readlink(out)}, which does not exist; "
            "it is neither followed nor replaced"
        )
    where = _nearest_existing(out.absolute())
    if not where.is_dir():
        raise OutputError(f"output {out}: {where} is not a folder")
    _probe(out, where)
    for item in (*writes, MANIFEST_NAME):
        target = out / item.rstrip("/")
        if target.is_symlink():
            raise OutputError(
                f"output {out}: {target} is a symbolic link (to {os.readlink(target)}), where "
                "this command writes; a link inside an output folder is neither followed nor "
                "replaced"
            )
        if target.exists() and target.is_dir() != item.endswith("/"):
            what = ("a folder, where this command writes a file" if target.is_dir()
                    else "a file, where this command writes a folder")  # fmt: skip
            raise OutputError(f"output {out}: {target} is {what}")
    return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files_under(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _read_manifest(out: Path) -> dict[str, Any]:
    try:
        data = json.loads((out / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


@contextlib.contextmanager
def staged_output(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a staging folder whose files move into ``out`` when the block succeeds.

    ``out`` is checked first (:func:`check_output`). A new ``out`` appears at once,
    complete (the staging folder is renamed into place). An existing one (empty, or
    any with ``overwrite``) receives each staged file by ``os.replace``; files of
    ``out`` that the block did not write are left as they are, and ``out`` gains
    ``.auvpf-output.json``, the list of the files this command wrote. On an
    exception nothing in ``out`` changes.
    """
    out = check_output(out, overwrite)
    existed = out.is_dir()
    if existed:
        for e in os.scandir(out):  # a swap that a killed command left half done: undone
            if e.name.endswith(STAGING_SUFFIX) and not _staging_owner_alive(e.name):
                roll_back_stale_swap(Path(e.path), out)
        remove_stale_temporaries(out, recursive=False)
        stage = make_staging(out, "output")
    else:
        parent = out.absolute().parent
        name = out.absolute().name
        if parent.is_dir():  # what a killed earlier run of this output left
            for e in os.scandir(parent):
                if (e.name.startswith(f".{name[:STAGING_NAME_CHARS]}.")
                        and e.name.endswith(STAGING_SUFFIX)
                        and not _staging_owner_alive(e.name)):  # fmt: skip
                    shutil.rmtree(e.path, ignore_errors=True)
        try:
            parent.mkdir(parents=True, exist_ok=True)
            stage = make_staging(parent, name)
        except OSError as exc:
            raise OutputError(f"output {out}: {describe_os_error(exc)}") from None
    try:
        yield stage
        files = _files_under(stage)
        manifest = {"files": {str(f): _sha256(stage / f) for f in files}}
        (stage / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
        if not existed:
            try:
                os.rename(stage, out)
            except OSError as exc:
                raise OutputError(
                    f"output {out}: appeared while this command ran ({exc.strerror}); "
                    "nothing was written"
                ) from None
            fsync_dir(out.absolute().parent)
            return
        _move_into(stage, out, files)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


def _link_in(out: Path, rel: Path) -> Path | None:
    """The first symbolic link on the way from ``out`` to ``out / rel`` (``rel`` itself
    included), or None."""
    here = out
    for part in rel.parts:
        here = here / part
        if here.is_symlink():
            return here
    return None


def _check_targets(stage: Path, out: Path, files: list[Path]) -> None:
    """Every target of ``files`` in ``out`` can take its file: no folder where a file goes,
    no file where a folder goes, and no symbolic link on the way (a link inside an output
    folder is neither followed nor replaced)."""
    for f in files:
        link = _link_in(out, f)
        if link is not None:
            raise OutputError(
                f"output {out}: {link} is a symbolic link (to {os.readlink(link)}), where this "
                "command writes; a link inside an output folder is neither followed nor "
                "replaced: remove it or choose another folder; nothing was written"
            )
        target = out / f
        if target.is_dir():
            raise OutputError(
                f"output {out}: {target} is a folder, where this command writes a file; "
                "nothing was written"
            )
        for parent in f.parents:
            if str(parent) != "." and (out / parent).exists() and not (out / parent).is_dir():
                raise OutputError(
                    f"output {out}: {out / parent} is a file, where this command writes a "
                    "folder; nothing was written"
                )
    device = os.stat(stage).st_dev
    for folder in sorted({out / p for f in files for p in f.parents}):
        if folder.is_dir() and os.stat(folder).st_dev != device:
            raise OutputError(
                f"output {out}: {folder} is on another file system (a mount point), where "
                "this command's files cannot be renamed into place; nothing was written"
            )
    if (out / MANIFEST_NAME).is_symlink() or (out / MANIFEST_NAME).is_dir():
        raise OutputError(
            f"output {out}: {out / MANIFEST_NAME} is not a plain file; nothing was written"
        )


#: in a staging folder: the swap under way (the files it replaces and those it adds)
SWAP_NAME = ".swap.json"
#: in a staging folder: hard links to the files the swap replaces (their old versions)
ASIDE_NAME = ".replaced"


def _keep_aside(src: Path, dst: Path) -> None:
    """``dst`` becomes the old version of ``src``: a hard link (free), else a copy."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:  # a file system without hard links
        shutil.copy2(src, dst, follow_symlinks=False)


def _undo_swap(stage: Path, out: Path, entries: list[tuple[str, bool]]) -> None:
    """Put ``out`` back as it was before a swap from ``stage`` began: each replaced file's
    old version back, each added file removed (``entries``: relative path, had an old
    file)."""
    for name, had in reversed(entries):
        with contextlib.suppress(OSError):
            if had and (stage / ASIDE_NAME / name).exists():
                os.replace(stage / ASIDE_NAME / name, out / name)
            elif not had and not (stage / name).exists() and (out / name).is_file():
                (out / name).unlink()  # it was moved in from the stage: this command's


def roll_back_stale_swap(stage: Path, out: Path) -> bool:
    """Undo the swap that a killed command left half done in its staging folder ``stage``
    (inside ``out``); returns whether there was one."""
    try:
        entries = json.loads((stage / SWAP_NAME).read_text(encoding="utf-8"))["entries"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    _undo_swap(stage, out, [(str(n), bool(h)) for n, h in entries])
    fsync_dir(out)
    return True


def _move_into(stage: Path, out: Path, files: list[Path]) -> None:
    """Swap the staged output set into ``out`` whole, or not at all.

    Every target is checked first (:func:`_check_targets`). The swap's list is written
    (the staging folder's ``.swap.json``) and each file it replaces is kept aside as a
    hard link, so that a failure part-way puts every file back, and a kill part-way is
    put back by the next command that writes there (:func:`roll_back_stale_swap`)."""
    _check_targets(stage, out, files)
    old = _read_manifest(out).get("files", {})
    names = [*(str(f) for f in files), MANIFEST_NAME]
    entries = [(n, (out / n).exists()) for n in names]
    for n, had in entries:
        if had:
            _keep_aside(out / n, stage / ASIDE_NAME / n)
    atomic_write(stage / SWAP_NAME, json.dumps({"entries": entries}) + "\n")
    made: list[Path] = []  # folders created in out, in creation order
    try:
        for n in names:
            for parent in reversed(Path(n).parents):
                if str(parent) != "." and not (out / parent).exists():
                    (out / parent).mkdir()
                    made.append(out / parent)
            if fault_point("output-swap"):
                crash()
            os.replace(stage / n, out / n)
    except BaseException:
        _undo_swap(stage, out, entries)
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    fsync_dir(out)
    (stage / SWAP_NAME).unlink()  # the commit point: from here on a kill leaves it whole
    left = sorted(n for n in old if n not in {str(f) for f in files} and (out / n).is_file())
    if left:
        print(
            f"note: {len(left)} file(s) of an earlier output remain in {out} (e.g. {left[0]}); "
            f"this command's files are listed in {out / MANIFEST_NAME}",
            file=sys.stderr,
        )


# ---------------------------------------------------------------------------- locks
try:  # pragma: no cover - always there on Linux and macOS
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]


def _describe_holder(info: dict[str, Any], command: bool = True) -> str:
    pid, host = info.get("pid", "?"), info.get("host", "?")
    since = info.get("since")
    when = f", since {since}" if since else ""
    cmd = info.get("command") if command else None
    return f"pid {pid} on host {host}{when}" + (f": {cmd}" if cmd else "")


class RunLock:
    """An exclusive lock on a run folder: ``<folder>/.auvpf.lock``.

    The lock file holds the holder's pid, host, start time and command line; the
    exclusion itself is an ``flock`` on it, which the kernel releases when the
    holder dies (however it dies). A second writer is refused with
    :class:`RunLockError` naming the holder; the lock of a holder that is no
    longer running is taken over, and :attr:`took_over` describes it.
    """

    def __init__(self, folder: str | Path, command: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command
        self.took_over: str | None = None
        self._fd: int | None = None

    def _read(self, fd: int) -> dict[str, Any]:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = b""
        while chunk := os.read(fd, 4096):
            raw += chunk
        try:
            data = json.loads(raw.decode() or "{}")
        except ValueError:
            return {"pid": "?", "host": "?"} if raw.strip() else {}
        return data if isinstance(data, dict) else {}

    def acquire(self) -> RunLock:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(
                f"{self.folder}: cannot lock the run folder ({describe_os_error(exc)})"
            ) from None
        try:
            held = self._lock(fd)
            old = self._read(fd)
            if not held:
                raise RunLockError(
                    f"{self.folder}: another process is writing this run ("
                    f"{_describe_holder(old)}); wait for it to end or stop it"
                )
            if old.get("pid") not in (None, os.getpid()):
                self.took_over = (
                    f"took over the lock of {self.folder} from {_describe_holder(old, False)}, "
                    "which is no longer running"
                )
            me = {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": self.command,
            }
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, (json.dumps(me) + "\n").encode())
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def _lock(self, fd: int) -> bool:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False
            return True
        # no flock (pragma: no cover): a live pid on this host holds it
        old = self._read(fd)  # pragma: no cover
        return not (
            old.get("host") == socket.gethostname()
            and isinstance(old.get("pid"), int)
            and pid_alive(old["pid"])
        )  # pragma: no cover

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, 0)  # an empty lock file is a free one
        if fcntl is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire() if self._fd is None else self

    def __exit__(self, *exc: object) -> None:
        self.release()
