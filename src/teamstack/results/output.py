"""The one way teamstack writes files: nothing of the user's is ever replaced or deleted.

Every writer of teamstack (``SimulationResult.save``, ``teamstack run``,
``plot_result``, ``plot_comparison``, ``animate_result``) goes through this
module:

* Each directory teamstack writes into holds a manifest,
  ``.teamstack-manifest.json``, listing the files and subdirectories that
  teamstack wrote there (a subdirectory teamstack created has its own
  manifest). A file that is not listed belongs to the user and is never
  replaced or deleted.
* :func:`output_directory` stages the new files in a hidden temporary
  directory and commits them only when the writer finishes without an
  exception: a directory that did not exist appears at once (one rename);
  into an existing directory each file is renamed into place (atomic per
  file, Ctrl-C deferred until the commit is complete) and, with
  ``replace=True`` (a new result), the files of the previous result that
  were not rewritten are removed — only files the manifest lists.
* A directory that exists, is not empty and was not written by teamstack is
  refused (:class:`~teamstack.errors.OutputPathError`, CLI exit 2) unless
  ``force=True`` (``--force``), which adds teamstack's files next to the
  user's; even then a user's file with the name of a file teamstack writes
  is refused, never replaced.
* :func:`output_file` does the same for one file (an animation): the path
  may be new or a file teamstack wrote before, never a user's file.
* Directories are created with the permissions of the umask (like any file
  the user writes), not the 0700 of :func:`tempfile.mkdtemp`.

Writers nest: a writer called on a directory inside an open staging
directory (e.g. ``plot_result(result, stage)`` inside ``teamstack run``)
writes straight into it and the outer commit covers it.

Results of teamstack 0.1 (no manifest, but a ``summary.json`` with
``meta.format = "teamstack-result"``) are recognised: their files with the
names teamstack writes count as teamstack's.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
import threading
import uuid
from pathlib import Path
from typing import Iterator, List, Optional, Set

from ..errors import OutputPathError

__all__ = ["MANIFEST", "output_directory", "output_file", "check_output_dir", "check_output_file", "owned_entries",
           "OutputPathError"]

MANIFEST = ".teamstack-manifest.json"
_MANIFEST_FORMAT = "teamstack-output"
_MANIFEST_VERSION = 1
_STAGE_PREFIX = ".teamstack-stage-"
_TMP_PREFIX = ".teamstack-tmp-"

_FORCE_HINT = ("choose another directory, or pass --force (Python: force=True) to add teamstack's files next "
               "to the ones already there (--force never replaces or deletes a file teamstack did not write)")

_active_stages: Set[Path] = set()
_active_lock = threading.Lock()


# ----------------------------------------------------------------------------
# permissions
# ----------------------------------------------------------------------------


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask is process-wide)
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _dir_mode() -> int:
    return 0o777 & ~_umask()


def _make_stage(parent: Path, prefix: str) -> Path:
    stage = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(stage, _dir_mode())  # mkdtemp makes it 0700; the result must follow the umask
    return stage


# ----------------------------------------------------------------------------
# manifests
# ----------------------------------------------------------------------------


class _Manifest:
    """What teamstack wrote in one directory. ``claimed``: the directory is a
    teamstack output directory (written by a directory writer, or --force);
    False when teamstack only put single files (animations) in a user's directory."""

    def __init__(self, files: Set[str], dirs: Set[str], claimed: bool) -> None:
        self.files, self.dirs, self.claimed = set(files), set(dirs), claimed

    @property
    def entries(self) -> Set[str]:
        return self.files | self.dirs


def _read_manifest(directory: Path) -> Optional[_Manifest]:
    path = directory / MANIFEST
    if not path.is_file():
        return _legacy_manifest(directory)
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        if not isinstance(doc, dict) or doc.get("format") != _MANIFEST_FORMAT:
            raise ValueError(f"no format = {_MANIFEST_FORMAT!r}")
        files = doc.get("files", [])
        dirs = doc.get("dirs", [])
        if not all(isinstance(n, str) and _plain_name(n) for n in list(files) + list(dirs)):
            raise ValueError("entries must be plain file names")
        return _Manifest(set(files), set(dirs), bool(doc.get("claimed", True)))
    except (OSError, ValueError, TypeError) as exc:
        raise OutputPathError(f"{path}: unreadable teamstack manifest ({exc}); teamstack cannot tell its files "
                              "from yours in this directory: remove its output files and the manifest yourself, "
                              "or write elsewhere") from None


def _plain_name(name: str) -> bool:
    return bool(name) and name not in (".", "..") and "/" not in name and (os.altsep or "/") not in name \
        and name != MANIFEST


def _write_manifest(directory: Path, m: _Manifest) -> None:
    doc = {"format": _MANIFEST_FORMAT, "version": _MANIFEST_VERSION, "claimed": m.claimed,
           "files": sorted(m.files), "dirs": sorted(m.dirs)}
    tmp = directory / f"{_TMP_PREFIX}{uuid.uuid4().hex[:8]}{MANIFEST}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1)
            fh.write("\n")
        os.replace(tmp, directory / MANIFEST)
    except BaseException:
        _unlink(tmp)
        raise


def _legacy_manifest(directory: Path) -> Optional[_Manifest]:
    """A result written by teamstack 0.1 (no manifest): its files with teamstack's names."""
    from .store import CSV_FILE, RESULT_FORMAT, SUMMARY_FILE, TRAJECTORY_FILE

    try:
        with open(directory / SUMMARY_FILE, encoding="utf-8") as fh:
            doc = json.load(fh)
        if doc["meta"]["format"] != RESULT_FORMAT:
            return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    from ..viz.plots import COMPARISON_PANELS, PANELS  # only for 0.1 results: matplotlib is heavy

    stems = set(PANELS) | set(COMPARISON_PANELS) | {"animation"}
    files, dirs = set(), set()
    for p in directory.iterdir():
        if p.is_file() and (p.name in (TRAJECTORY_FILE, SUMMARY_FILE, CSV_FILE)
                            or "." in p.name and p.name.split(".")[0] in stems):
            files.add(p.name)
        elif p.is_dir() and not p.is_symlink() and _legacy_manifest(p) is not None:
            dirs.add(p.name)
    return _Manifest(files, dirs, True)


def owned_entries(directory: os.PathLike) -> Optional[Set[str]]:
    """Names of the entries of ``directory`` that teamstack wrote (None: no manifest)."""
    m = _read_manifest(Path(directory))
    return None if m is None else m.entries


# ----------------------------------------------------------------------------
# checks
# ----------------------------------------------------------------------------


def _is_internal(name: str) -> bool:
    return name == MANIFEST or name.startswith(_STAGE_PREFIX) or name.startswith(_TMP_PREFIX)


def check_output_dir(directory: os.PathLike, *, force: bool = False) -> None:
    """Raise :class:`OutputPathError` unless teamstack may write into ``directory``:
    it does not exist yet, is empty, or is a teamstack output directory
    (or ``force`` is set). Call it before long work, so that a refusal comes first."""
    d = Path(directory)
    if _inside_stage(d):
        return
    if d.is_symlink() and not d.exists():
        raise OutputPathError(f"{d}: is a dangling symbolic link")
    if not d.exists():
        return
    if not d.is_dir():
        raise OutputPathError(f"{d}: exists and is not a directory")
    if force:
        return
    m = _read_manifest(d)
    if m is not None and m.claimed:
        return
    foreign = sorted(p.name for p in d.iterdir() if not _is_internal(p.name) and (m is None or p.name not in m.entries))
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise OutputPathError(f"{d}: is not a teamstack output directory (it holds {len(foreign)} "
                              f"entr{'y' if len(foreign) == 1 else 'ies'} teamstack did not write: {shown}); "
                              f"teamstack does not write into it so as not to touch them: {_FORCE_HINT}")


def _inside_stage(path: Path) -> Optional[Path]:
    with _active_lock:
        if not _active_stages:
            return None
        stages = list(_active_stages)
    p = Path(os.path.abspath(path))
    for s in stages:
        if p == s or s in p.parents:
            return s
    return None


# ----------------------------------------------------------------------------
# commit
# ----------------------------------------------------------------------------


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Ctrl-C during the block is delivered (as KeyboardInterrupt) when it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: List[int] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    except (ValueError, OSError):  # no signals here (embedded interpreter...)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _stamp(stage_dir: Path, claimed: bool = True) -> None:
    """Write the manifest of every directory of a staged tree (its content is all teamstack's)."""
    files, dirs = set(), set()
    for p in stage_dir.iterdir():
        if p.name == MANIFEST:
            continue
        if p.is_dir() and not p.is_symlink():
            _stamp(p)
            dirs.add(p.name)
        else:
            files.add(p.name)
    _write_manifest(stage_dir, _Manifest(files, dirs, claimed))


def _plan(src: Path, dst: Path) -> List[str]:
    """Conflicts of merging the staged tree src into the existing directory dst:
    entries of dst that src would replace but teamstack did not write (a
    subdirectory is teamstack's if it is listed or has a manifest of its own)."""
    m = _read_manifest(dst) or _Manifest(set(), set(), False)
    conflicts = []
    for p in src.iterdir():
        if p.name == MANIFEST:
            continue
        target = dst / p.name
        if not (target.exists() or target.is_symlink()):
            continue
        new_is_dir = p.is_dir() and not p.is_symlink()
        old_is_dir = target.is_dir() and not target.is_symlink()
        if new_is_dir and old_is_dir:
            if p.name not in m.dirs:
                try:
                    check_output_dir(target)
                except OutputPathError:
                    conflicts.append(str(target))
                    continue
            conflicts += _plan(p, target)
        elif new_is_dir or old_is_dir or p.name not in m.files:
            conflicts.append(str(target))
    return conflicts


def _merge(src: Path, dst: Path, replace: bool, claim: bool) -> None:
    """Move the staged tree src into dst (planned by _plan: no conflicts)."""
    old = _read_manifest(dst) or _Manifest(set(), set(), False)
    new_files: set[str] = set()
    new_dirs: set[str] = set()
    for p in src.iterdir():
        if p.name == MANIFEST:
            continue
        (new_dirs if p.is_dir() and not p.is_symlink() else new_files).add(p.name)
    claimed = old.claimed or claim
    # first record everything (old and new): a crash at any point leaves no file of ours unlisted
    _write_manifest(dst, _Manifest(old.files | new_files, old.dirs | new_dirs, claimed))
    for name in sorted(new_files):
        os.replace(src / name, dst / name)
    for name in sorted(new_dirs):
        if (dst / name).is_dir():
            _merge(src / name, dst / name, replace, True)
        else:
            _stamp(src / name)
            os.replace(src / name, dst / name)
    files, dirs = old.files | new_files, old.dirs | new_dirs
    if replace:
        for name in sorted(old.files - new_files):
            _unlink(dst / name)
            files.discard(name)
        for name in sorted(old.dirs - new_dirs):
            _remove_owned(dst / name)
            dirs.discard(name)
    _write_manifest(dst, _Manifest(files, dirs, claimed))


def _remove_owned(directory: Path) -> None:
    """Remove what teamstack wrote in ``directory`` (recursively), and the directory if
    nothing else is left (the user's files stay, and so does their directory)."""
    if not directory.is_dir() or directory.is_symlink():
        return
    m = _read_manifest(directory)
    if m is None:
        return
    for name in m.files:
        _unlink(directory / name)
    for name in m.dirs:
        _remove_owned(directory / name)
    _unlink(directory / MANIFEST)
    try:
        directory.rmdir()
    except OSError:  # the user's files are in it
        pass


def _register_in_parent(d: Path) -> None:
    """A new directory inside a teamstack output directory (a variant saved next to
    the base result) is listed there too."""
    try:
        m = _read_manifest(d.parent)
    except OutputPathError:
        return
    if m is not None and m.claimed and d.name not in m.dirs:
        m.dirs.add(d.name)
        _write_manifest(d.parent, m)


@contextlib.contextmanager
def output_directory(directory: os.PathLike, *, replace: bool = True, force: bool = False) -> Iterator[Path]:
    """Yield a staging directory whose files are committed into ``directory`` when
    the block ends without an exception (see the module docstring).

    Parameters
    ----------
    replace : bool
        True: the block writes a complete new output (a result): files of the
        previous output that the block did not write again are removed (only
        files teamstack wrote). False: the files are added (figures next to a
        result), replacing only the ones with the same names.
    force : bool
        Also write into a non-empty directory that teamstack did not write
        (next to the user's files, which are never replaced).

    Raises
    ------
    OutputPathError
        If ``directory`` is not teamstack's to write (checked before the
        block runs and again before the commit) or a file to be written
        has the name of a user's file.
    """
    d = Path(directory)
    if _inside_stage(d):  # a writer nested in another: the outer commit covers it
        d.mkdir(parents=True, exist_ok=True)
        yield d
        return
    check_output_dir(d, force=force)
    d.parent.mkdir(parents=True, exist_ok=True)
    existed = d.is_dir()
    stage = _make_stage(d if existed else d.parent, _STAGE_PREFIX)
    key = Path(os.path.abspath(stage))
    with _active_lock:
        _active_stages.add(key)
    try:
        try:
            yield stage
        finally:
            with _active_lock:
                _active_stages.discard(key)
        with _sigint_deferred():
            if not existed and not (d.exists() or d.is_symlink()):
                _stamp(stage)
                os.replace(stage, d)
                _register_in_parent(d)
            else:
                check_output_dir(d, force=force)
                conflicts = _plan(stage, d)
                if conflicts:
                    shown = ", ".join(conflicts[:3]) + (", ..." if len(conflicts) > 3 else "")
                    raise OutputPathError(f"{d}: teamstack would replace {len(conflicts)} file(s) it did not "
                                          f"write ({shown}); nothing was written. Move them away or write "
                                          "elsewhere")
                _merge(stage, d, replace, claim=True)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


@contextlib.contextmanager
def output_file(path: os.PathLike) -> Iterator[Path]:
    """Yield a temporary path (same directory, same suffix) that replaces ``path``
    when the block ends without an exception.

    ``path`` may be new or a file teamstack wrote; a user's file is refused
    (:class:`OutputPathError`) before the block runs. The parent directory
    must exist; the file is recorded in its manifest.
    """
    p = Path(path)
    if _inside_stage(p.parent):
        yield p
        return
    parent = p.parent
    check_output_file(p)
    tmp = parent / f"{_TMP_PREFIX}{uuid.uuid4().hex[:8]}-{p.name}{''.join(p.suffixes[-1:])}"
    try:
        yield tmp
        with _sigint_deferred():
            check_output_file(p)
            m = _read_manifest(parent) or _Manifest(set(), set(), False)
            if p.name not in m.files:
                m.files.add(p.name)
                _write_manifest(parent, m)
            os.replace(tmp, p)
    finally:
        _unlink(tmp)


def check_output_file(path: os.PathLike) -> None:
    """Raise :class:`OutputPathError` unless teamstack may write the file ``path``:
    its directory exists and it is new or a file teamstack wrote."""
    p = Path(path)
    if _inside_stage(p.parent):
        return
    if not p.parent.is_dir():
        raise OutputPathError(f"{p.parent}: no such directory")
    if not (p.exists() or p.is_symlink()):
        return
    if p.is_dir():
        raise OutputPathError(f"{p}: is a directory")
    m = _read_manifest(p.parent)
    if m is None or p.name not in m.files:
        raise OutputPathError(f"{p}: exists and was not written by teamstack; teamstack never replaces a file "
                              "it did not write: choose another output name, or remove the file yourself")
