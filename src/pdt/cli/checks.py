"""The `pdt` command's checks, run before any work: every count, size and seed against its range
(as argparse types), and every path (`check_paths`): inputs readable, outputs writable, no output
equal to an input or to another output of the same run. A failed check is a PdtError (or, for an
argument, an argparse error that `Parser` turns into the same one line), so a bad request costs
nothing and leaves nothing behind."""
from __future__ import annotations

import argparse
import errno
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from pdt.errors import PdtError
from pdt.limits import MAX_POINTS, MAX_SEED



class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one `pdt: error:` line and exit status 1, as for every
    other bad input (argparse's own: a usage block and status 2)."""

    def error(self, message: str):  # noqa: D102 (argparse API)
        self.exit(1, f"pdt: error: {message} (see {self.prog} --help)\n")


def integer(lo: int, hi: int | None = None):
    """An argparse type: an integer in [lo, hi]."""
    span = f"from {lo} to {hi}" if hi is not None else f"at least {lo}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (give one {span})") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{value} is out of range (give an integer {span})")
        return value

    return parse


def real(lo: float | None = None, hi: float | None = None, *, above: bool = False):
    """An argparse type: a finite number >= lo (> lo with `above`) and <= hi."""
    parts = [f"{'above' if above else 'at least'} {lo:g}" if lo is not None else "",
             f"at most {hi:g}" if hi is not None else ""]
    span = " and ".join(p for p in parts if p) or "finite"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or (lo is not None and (value <= lo if above else value < lo)) or (
                hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{text} is out of range (give a finite number {span})")
        return value

    return parse


SEED = integer(0, MAX_SEED)
POINTS = integer(1, MAX_POINTS)
STEPS = integer(1)  # the upper end is the checkpoint's T, checked once it is loaded (api.check_steps)
POSITIVE = real(0.0, above=True)
NON_NEGATIVE = real(0.0)


def _stat_input(path: Path) -> None:
    try:
        os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise PdtError(f"{path}: a symbolic link loop") from None
        if exc.errno == errno.ENOENT:
            raise PdtError(f"{path}: {'broken symbolic link' if path.is_symlink() else 'file not found'}") from None
        raise PdtError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not os.access(path, os.R_OK):
        raise PdtError(f"{path}: cannot be read (permission denied)")


def _writable_folder(folder: Path, what: Path) -> None:
    if not folder.exists():
        raise PdtError(f"{what}: folder {folder} does not exist")
    if not folder.is_dir():
        raise PdtError(f"{what}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PdtError(f"{what}: cannot write in folder {folder} (permission denied)")
    try:  # the access bits do not tell everything (root, read-only or virtual file systems): try it
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".pdt-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise PdtError(f"{what}: cannot write in folder {folder} ({exc.strerror or exc})") from None


def _existing(folder: Path) -> Path:
    """`folder` or its nearest existing ancestor (the one the command would make folders in)."""
    while not folder.exists() and folder != folder.parent and not folder.is_symlink():
        folder = folder.parent
    return folder


def _same(a: Path, b: Path) -> bool:
    if os.path.abspath(a) == os.path.abspath(b) or a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_paths(inputs: Iterable[str | os.PathLike | None] = (), files: Iterable[str | os.PathLike] = (),
                folders: Iterable[str | os.PathLike] = ()) -> None:
    """Before any work: every input exists and can be read (a folder input: its files count as inputs);
    every output file names no folder and lies in an existing, writable folder; every output folder
    is a folder or can be made; no output is an input, and no two outputs are one file."""
    ins = [Path(p) for p in inputs if p is not None and str(p) != ""]
    for p in ins:
        _stat_input(p)
    readable = []
    for p in ins:
        readable += sorted(q for q in p.iterdir() if q.is_file()) if p.is_dir() else [p]
    outs = [Path(f) for f in files]
    for d in map(Path, folders):
        if d.exists() and not d.is_dir():
            raise PdtError(f"{d}: exists and is not a folder")
        _writable_folder(_existing(d), d)
    for f in outs:
        if f.is_dir():
            raise PdtError(f"{f}: is a folder; give a file name")
        _writable_folder(_existing(f.parent), f)
    for f in outs:
        for i in readable:
            if _same(f, i):
                raise PdtError(f"{f}: is an input of this command ({i}); writing it would destroy it; "
                               "give another output name")
    for k, f in enumerate(outs):
        for g in outs[:k]:
            if _same(f, g):
                raise PdtError(f"{f}: two outputs of this command would be the same file; give another name")

