"""The ``spinefem`` command: one subcommand per module of :mod:`spinefem.commands`.

A command module has a docstring whose first line is its help, ``add_arguments(parser)`` and
``run(args) -> int``. Every command gets ``--config FILE``; commands that write results (all but
those with ``WRITES_OUTPUT = False``) also get ``--out DIR`` and ``--force``. Heavy imports
(dolfinx, gmsh) belong inside ``run`` so that ``spinefem --help`` is quick.

Exit codes: 0 success, 1 internal error (a bug: traceback shown), 2 bad input (one line, no
traceback), 3 non-convergence (one line; completed results kept), 4 a result could not be written
(disk full, read-only or failing storage: one line; completed results kept, --resume continues),
130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
import time
from collections.abc import Sequence
from types import ModuleType

from spinefem import __version__
from spinefem.errors import EXIT_FAILURE, EXIT_STORAGE, SpinefemError, storage_message

log = logging.getLogger(__name__)

#: How long a failing rank waits for the others to fail too before aborting them all.
AGREE_SECONDS = 5.0
#: How long the aborting rank waits after printing, so mpiexec forwards the message first.
ABORT_GRACE_SECONDS = 1.0


def _command_modules() -> dict[str, ModuleType]:
    import spinefem.commands as pkg

    modules = {}
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        modules[info.name.replace("_", "-")] = importlib.import_module(
            f"spinefem.commands.{info.name}")
    return modules


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every discovered subcommand."""
    parser = argparse.ArgumentParser(
        prog="spinefem",
        description="Finite element model of the human lumbar L4-L5-S1 segment (FEniCSx). "
                    "Run under MPI as: mpirun -n 2 spinefem COMMAND ...",
        epilog="exit codes: 0 success, 1 internal error, 2 bad input, 3 non-convergence "
               "(completed results kept), 4 a result could not be written (disk full; "
               "completed results kept, --resume continues), 130 interrupted")
    parser.add_argument("--version", action="version", version=f"spinefem {__version__}")
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    verbosity.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in _command_modules().items():
        doc = (module.__doc__ or name).strip().splitlines()
        p = sub.add_parser(name, help=doc[0].rstrip("."), description="\n".join(doc),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--config", metavar="FILE", default=None,
                       help="TOML file over the embedded defaults (see: spinefem config show)")
        if getattr(module, "WRITES_OUTPUT", True):
            p.add_argument("--out", metavar="DIR", required=True,
                           help="directory for the results (nothing is written elsewhere)")
            p.add_argument("--force", action="store_true",
                           help="overwrite results already in --out")
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _agree_and_exit(code: int, message: str | None) -> None:
    """Exit with ``code`` on every rank, printing ``message`` once.

    If every rank reaches this point (the error was raised everywhere, as validation errors are)
    rank 0 prints and all exit together. If the others do not arrive within AGREE_SECONDS (an
    error on one rank only, the others blocked in a collective), this rank prints and aborts
    the whole job, so no rank is left hanging.
    """
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    if comm.size > 1:
        request = comm.Ibarrier()
        deadline = time.monotonic() + AGREE_SECONDS
        while not request.Test():
            if time.monotonic() > deadline:
                if message:
                    print(f"spinefem: error (rank {comm.rank}): {message}", file=sys.stderr,
                          flush=True)
                # give mpiexec's output forwarding time to deliver the message: MPI_Abort
                # tears the job down at once and has been seen to drop what was printed
                time.sleep(ABORT_GRACE_SECONDS)
                comm.Abort(code)
            time.sleep(0.01)
    if message and comm.rank == 0:
        print(f"spinefem: error: {message}", file=sys.stderr, flush=True)
    sys.exit(code)


def _fault_injection() -> None:
    """Raise on one rank only when SPINEFEM_FAIL_ON_RANK names it (for reliability tests).

    This is how the tests check that an error on one rank never leaves the others hanging.
    """
    import os

    rank = os.environ.get("SPINEFEM_FAIL_ON_RANK")
    if rank is None:
        return
    from mpi4py import MPI

    from spinefem.errors import InputError

    if str(MPI.COMM_WORLD.rank) == rank:
        raise InputError(f"injected failure on rank {rank} (SPINEFEM_FAIL_ON_RANK)")
    MPI.COMM_WORLD.barrier()  # the other ranks block in a collective, as real work would


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spinefem`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from spinefem.logs import setup_logging

    setup_logging(logging.DEBUG if args.verbose else logging.WARNING if args.quiet
                  else logging.INFO)
    try:
        _fault_injection()
        code = args._run(args)
    except SpinefemError as exc:
        _agree_and_exit(exc.exit_code, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except KeyboardInterrupt:
        _agree_and_exit(130, "interrupted")
    except OSError as exc:
        message = storage_message(exc)
        if message is None:
            _internal_error(exc)
        _agree_and_exit(EXIT_STORAGE, message)
    except Exception as exc:
        _internal_error(exc)
    return int(code or 0)


def _internal_error(exc: BaseException) -> None:
    """An internal error (a bug): its traceback, then exit 1 on every rank."""
    import traceback

    traceback.print_exception(exc)
    _agree_and_exit(EXIT_FAILURE, None)


def script_main(fixed: Sequence[str], argv: Sequence[str] | None = None,
                defaults: Sequence[str] = ()) -> int:
    """Entry of a ``studies/`` script: the command ``fixed`` with the user's options.

    ``fixed`` is the command and the options that make the figure (e.g. ``["rom", "--segment",
    "L4-L5", "--stage", "intact"]``); ``argv`` (default ``sys.argv[1:]``) the user's options,
    passed through (``--out DIR``, ``--config FILE``, ``--force``, ``--refine K``, ... as the
    command takes them: its defaults and its validation). ``defaults`` come before ``argv``, so
    the user's own value of the same option replaces them. An option of ``fixed`` given again
    is bad input (exit 2): the script is that figure.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    taken = {a.split("=", 1)[0] for a in fixed[1:] if a.startswith("--")}
    clash = sorted({a.split("=", 1)[0] for a in args} & taken)
    if clash:
        from spinefem.errors import EXIT_INPUT

        _agree_and_exit(EXIT_INPUT, f"{', '.join(clash)}: set by this script "
                                    f"(spinefem {' '.join(fixed)})")
    return main([fixed[0], *defaults, *args, *fixed[1:]])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
