"""``scripts/write_configs``: write the default files of ``config/`` from their schemas.

Without arguments every file of :data:`dra_mppi_ros.tools.config_files.CONFIG_FILES` that differs from its
schema's rendering is rewritten (the others are left untouched). ``--check`` writes nothing and names each file
that differs or is missing: exit status 1 when there is one, 0 when all match. ``--dir`` works on another folder
than the source tree's ``config/``. Exit status 2: a schema cannot be rendered or a file cannot be written.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional

from dra_mppi_ros.configuration.files import source_config_dir
from dra_mppi_ros.tools.config_files import CONFIG_FILES, stale_files, write_files


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="write_configs", description=__doc__.splitlines()[0].strip("`: "))
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 naming each file that differs from its schema's rendering")
    parser.add_argument("--dir", default=None, metavar="DIR",
                        help="folder of the files (default: the source tree's config/, %s)" % source_config_dir())
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.check:
            stale = stale_files(args.dir)
            for path in stale:
                print("write_configs: %s differs from its schema's rendering (run scripts/write_configs)" % path,
                      file=sys.stderr)
            return 1 if stale else 0
        written = write_files(args.dir)
    except (OSError, ValueError) as exc:
        print("write_configs: %s" % exc, file=sys.stderr)
        return 2
    for path in written:
        print("write_configs: wrote %s" % path)
    if not written:
        print("write_configs: all %d files up to date" % len(CONFIG_FILES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
