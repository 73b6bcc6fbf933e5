"""Run the spinefem command line with a disk that fills up at a given write.

    python fail_write.py NAME:K -- spinefem arguments...

The K-th write (from 1) of a result file named NAME through spinefem's atomic writer
(:func:`spinefem.io.outputs.atomic_write_bytes`, which every record, table and summary goes
through) raises ``OSError(ENOSPC)`` naming the file, as a full disk does; the file is left as it
was. Other writes go through.
"""

from __future__ import annotations

import errno
import os
import sys
from pathlib import Path

import spinefem  # noqa: F401  (orders the FEniCSx stack before mpi4py)


def main(argv: list[str]) -> int:
    where, sep, *args = argv
    assert sep == "--", argv
    name, k = where.rsplit(":", 1)
    import spinefem.io.outputs as outputs

    write = outputs.atomic_write_bytes
    count = {"n": 0}

    def filling_write(path, data):
        if Path(path).name == name:
            count["n"] += 1
            if count["n"] == int(k):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        write(path, data)

    outputs.atomic_write_bytes = filling_write
    from spinefem.cli import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
