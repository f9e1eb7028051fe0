"""Output paths of the command-line tools, checked before any work starts.

A report path that cannot be written should be one clear line at start-up, not a traceback after minutes of
runs or scoring. The checks ask the file system (a probe file is created and removed), so they hold for any
user, root included, and for read-only mounts.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from typing import Optional


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the option and the path."""


def check_output_file(path: Optional[str], option: str) -> None:
    """``path`` can be written as a file: an existing writable file, or a new one in an existing writable
    directory. ``None`` (not asked for) and ``-`` (stdout) pass. Raises OutputPathError."""
    if path is None or path == "-":
        return
    if os.path.isdir(path):
        raise OutputPathError("%s %s: is a directory, not a file" % (option, path))
    if os.path.exists(path):
        try:
            with open(path, "a"):
                pass
        except OSError as exc:
            raise OutputPathError("%s %s: cannot write: %s" % (option, path, exc.strerror or exc)) from None
        return
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise OutputPathError("%s %s: %s is not an existing directory" % (option, path, parent))
    _probe(parent, option, path)


def check_output_dir(path: Optional[str], option: str) -> None:
    """``path`` can hold output files: an existing writable directory, or one ``os.makedirs`` can create (its
    nearest existing ancestor is a writable directory). ``None`` passes. Raises OutputPathError."""
    if path is None:
        return
    existing = _nearest_existing(path)
    if not os.path.isdir(existing):
        what = "is not a directory" if existing == os.path.abspath(path) else "%s is not a directory" % existing
        raise OutputPathError("%s %s: %s" % (option, path, what))
    _probe(existing, option, path)


def check_free_space(path: str, needed_bytes: float, option: str, what: str, otherwise: str = "") -> None:
    """The file system that ``path`` (or its nearest existing ancestor) is on has ``needed_bytes`` free for
    ``what`` (e.g. "412 runs' bags"); raises OutputPathError naming both amounts (and ``otherwise``, what the
    user can do instead). A campaign that fills the disk an hour in fails its last runs one by one; this says so
    before the first."""
    free = shutil.disk_usage(_nearest_existing(path)).free
    if free < needed_bytes:
        raise OutputPathError("%s %s: %s need about %s, and its file system has %s free (free some space, or point "
                              "%s at a larger disk)%s" % (option, path, what, _size(needed_bytes), _size(free), option,
                                                          "; " + otherwise if otherwise else ""))


#: A run's bag on disk (MB), for :func:`check_bag_space`: 3614 bags of the full campaign took 15.3 GB, 4.2 MB
#: each on average (the campaign's ``megabytes_per_bag`` default).
MEGABYTES_PER_BAG = 4.5

#: The flag of every tool that records runs to skip :func:`check_bag_space`.
IGNORE_DISK_SPACE = "--ignore-disk-space"


def check_bag_space(out: str, runs: int, megabytes_per_bag: float = MEGABYTES_PER_BAG, key: str = "") -> None:
    """``runs`` bags of ``megabytes_per_bag`` fit the file system of the bag folder ``out`` (option ``--out``);
    else OutputPathError naming the amounts and :data:`IGNORE_DISK_SPACE`. ``key``: the config key of the size,
    named in the message."""
    if runs > 0:
        check_free_space(out, runs * megabytes_per_bag * 1e6, "--out", "%d runs' bags (%.1f MB each%s)" % (
            runs, megabytes_per_bag, ", " + key if key else ""), IGNORE_DISK_SPACE + " runs anyway")


def add_disk_space_argument(parser: argparse.ArgumentParser, key: str = "") -> None:
    """The flag that skips the free-space check of the bags (``output_paths.check_bag_space``); ``key``: the
    config key of a bag's size, if any."""
    parser.add_argument(IGNORE_DISK_SPACE, action="store_true",
                        help="run even when the bag folder's file system has less free space than the runs' bags "
                             "need (%s each)" % (key or "%.1f MB" % MEGABYTES_PER_BAG))


def _size(n: float) -> str:
    return "%.1f GB" % (n / 1e9) if n >= 1e8 else "%.0f MB" % (n / 1e6)


def _nearest_existing(path: str) -> str:
    existing = os.path.abspath(path)
    while not os.path.lexists(existing):
        existing = os.path.dirname(existing)
    return existing


def _probe(directory: str, option: str, path: str) -> None:
    try:
        handle, name = tempfile.mkstemp(prefix=".write-check-", dir=directory)
    except OSError as exc:
        raise OutputPathError("%s %s: cannot write in %s: %s" % (option, path, directory, exc.strerror or exc)
                              ) from None
    os.close(handle)
    os.remove(name)
