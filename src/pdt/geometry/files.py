"""Input files and atomic output files.

Input: `check_input_file` / `read_input_bytes` turn a missing, non-regular, empty or unreadable
file into a `PdtError` naming the path, so that every reader reports those alike.

Every file pdt writes goes through `atomic_write`: a temporary file in the same directory,
renamed over the destination only once complete, so an interrupted run never leaves a
half-written output behind. `OutputSet` makes all of one command's outputs appear together, or
none of them.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from pdt.errors import PdtError

__all__ = ["check_input_file", "read_input_bytes", "temporary_path", "remove_stale_temporaries", "OutputSet",
           "make_folder", "atomic_write"]


def check_input_file(path: str | os.PathLike) -> Path:
    """The path of an existing, non-empty regular file; PdtError naming the path otherwise."""
    path = Path(path)
    if not path.exists():
        raise PdtError(f"{path}: file not found")
    if not path.is_file():
        raise PdtError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise PdtError(f"{path}: file is empty")
    return path


def read_input_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of an existing, non-empty regular file (`check_input_file`)."""
    path = check_input_file(path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise PdtError(f"{path}: cannot be read ({exc.strerror or exc})") from None


# ---------------------------------------------------------------------------------------------
# writing


_TMP_MARK = ".pdt-tmp-"  # temporary files: .<name>.pdt-tmp-<pid>-<random><suffix>


def temporary_path(path: str | os.PathLike) -> Path:
    """A new, empty temporary file beside `path`, named `.<name>.pdt-tmp-<pid>-<random><suffix>`: hidden,
    with the destination's suffix (for writers that infer the format) and the writing process's id, so
    that `remove_stale_temporaries` can tell a dead writer's leftovers from a live one's. Stale leftovers
    of the same destination are removed first. PdtError when the folder is missing or not writable."""
    path = Path(path)
    if not path.parent.is_dir():
        raise PdtError(f"{path}: directory {path.parent} does not exist")
    remove_stale_temporaries(path.parent, path.name)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}{_TMP_MARK}{os.getpid()}-",
                                   suffix=path.suffix)
    except OSError as exc:
        raise PdtError(f"{path}: cannot write in {path.parent} ({exc.strerror or exc})") from None
    os.close(fd)
    return Path(tmp)


def remove_stale_temporaries(folder: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove the temporary files (see `temporary_path`) in `folder` whose writing process is gone:
    what a killed run left behind. With `name`, only those of that destination. Returns them."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        head, mark, rest = e.name.partition(_TMP_MARK)
        if not mark or not head.startswith(".") or (name is not None and head != f".{name}"):
            continue
        pid = rest.split("-", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        try:
            os.unlink(e.path)
            removed.append(Path(e.path))
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


class OutputSet:
    """All of one command's outputs, or none: inside `with OutputSet():`, every `atomic_write` leaves
    its complete temporary file in place and registers it; leaving the block normally renames them all
    onto their destinations, leaving it by an exception removes them (and the folders made with
    `mkdir`), so a failure after the first output was computed leaves nothing behind.

    With `defer=False` (a command that reads its own outputs back, such as `pdt demo`) each output is
    renamed into place at once, and a failure removes the outputs that did not exist before.
    """

    _active: "OutputSet | None" = None

    def __init__(self, defer: bool = True) -> None:
        self.defer = defer
        self.staged: list[tuple[Path, Path]] = []
        self.created: list[Path] = []
        self.made: list[Path] = []

    def mkdir(self, folder: str | os.PathLike) -> Path:
        """Make `folder` (and missing parents), removed again if the command fails."""
        folder = Path(folder)
        missing = [d for d in [folder, *folder.parents] if not d.exists()]
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise PdtError(f"{folder}: cannot make the folder ({exc.strerror or exc})") from None
        self.made += missing
        return folder

    def __enter__(self) -> "OutputSet":
        if OutputSet._active is not None:
            raise RuntimeError("OutputSet blocks do not nest")
        OutputSet._active = self
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        OutputSet._active = None
        if kind is None:
            try:
                for tmp, path in self.staged:
                    os.replace(tmp, path)
                return False
            except OSError as e:
                self._rollback()
                raise PdtError(f"cannot write the outputs ({e.strerror or e}: {e.filename})") from None
        self._rollback()
        return False

    def _rollback(self) -> None:
        for tmp in [t for t, _ in self.staged] + self.created:
            Path(tmp).unlink(missing_ok=True)
        for d in self.made:  # deepest first
            try:
                d.rmdir()
            except OSError:
                pass


def make_folder(folder: str | os.PathLike) -> Path:
    """mkdir -p, through the active `OutputSet` (removed again if its command fails) if there is one."""
    if OutputSet._active is not None:
        return OutputSet._active.mkdir(folder)
    Path(folder).mkdir(parents=True, exist_ok=True)
    return Path(folder)


def atomic_write(path: str | os.PathLike, write_fn: Callable[[Path], None]) -> Path:
    """Call `write_fn(tmp_path)` on a temporary file beside `path` (`temporary_path`), then rename it
    onto `path`; inside an `OutputSet` block the rename waits for the block's end.

    If `write_fn` raises, the temporary file is removed, `path` is left untouched, and the
    exception propagates (an OSError as PdtError). Returns `path` as a Path.
    """
    path = Path(path)
    if path.is_dir():
        raise PdtError(f"{path}: is a folder; give a file name")
    tmp = temporary_path(path)
    try:
        write_fn(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        active = OutputSet._active
        if active is not None and active.defer:
            active.staged.append((tmp, path))
        else:
            if active is not None and not path.exists():
                active.created.append(path)
            os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise PdtError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
