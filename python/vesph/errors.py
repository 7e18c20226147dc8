"""vesph's exceptions and the ``vesph`` command's exit codes, in one place.

Every exception a user can meet derives from :class:`VesphError`. Each keeps
the built-in base it replaces (``ValueError`` for bad input, ``RuntimeError``
for a failed run, ``OSError`` for output that cannot be written), so code that
caught those goes on working. ``EXIT_CODES`` is the table the CLI maps them
to; docs/quickstart.md prints it.
"""

from __future__ import annotations


class VesphError(Exception):
    """Base of every vesph error."""

    exit_code = 1


class InputError(VesphError, ValueError):
    """Bad input: parameters, initial conditions, command-line options, files to read."""

    exit_code = 2


class RunFailed(VesphError, RuntimeError):
    """The run stopped on a physical or numerical failure (base of the two below)."""

    exit_code = 1


class SolverError(RunFailed):
    """An iterative solver (smoothing lengths, pa's y, volume's SOR/CG) did not converge."""


class NonPhysicalError(RunFailed):
    """A particle's state became non-finite or non-positive."""


class OutputError(VesphError, OSError):
    """A snapshot, checkpoint or log could not be written (disk full, permissions, ...)."""

    exit_code = 4


class MaxStepsReached(VesphError):
    """time.max_steps was reached before time.end; a checkpoint was written."""

    exit_code = 3


class EngineUnusable(VesphError, RuntimeError):
    """A step failed part-way; the engine refuses further calls."""

    exit_code = 1


#: exit status of ``vesph`` -> meaning (documented in docs/quickstart.md)
EXIT_CODES = {
    0: "success",
    1: "the run failed (solver did not converge, non-physical state); the last good checkpoint is kept",
    2: "bad input: parameters, initial conditions, options or files",
    3: "time.max_steps reached before time.end; a checkpoint was written, continue with --resume",
    4: "output could not be written (disk full, permissions); earlier output is intact",
    130: "stopped by SIGINT (Ctrl-C); a checkpoint was written",
    143: "stopped by SIGTERM; a checkpoint was written",
}


def exit_code_table() -> str:
    """EXIT_CODES as a Markdown table (README.md and docs/quickstart.md hold it; a test checks them)."""
    rows = ["| exit status | meaning |", "|---|---|"]
    rows += [f"| {code} | {meaning} |" for code, meaning in EXIT_CODES.items()]
    return "\n".join(rows) + "\n"
