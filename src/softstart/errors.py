"""Failures a study reports in one line, each with the exit code the CLI gives it."""

from __future__ import annotations

from pathlib import Path

EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_SOLVER = 2, 3, 4
REQUIRED = object()


class ProblemError(ValueError):
    """A problem file that cannot be used; ``str()`` is the one-line message."""

    def __init__(self, file, key: str, expected: str, got=REQUIRED):
        msg = f"{file}: {key}: expected {expected}"
        if got is not REQUIRED:
            shown = repr(got)
            msg += f", got {shown if len(shown) <= 60 else shown[:57] + '...'}"
        super().__init__(" ".join(msg.split()))  # always one line
        self.key, self.expected, self.value = key, expected, got


def read_text(path, what: str) -> str:
    """The UTF-8 text of a file the user names (``what``: "an existing problem file"...); ``ProblemError`` naming
    the file otherwise."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError(path, "(file)", what) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ProblemError(path, "(file)", f"a readable UTF-8 text file ({type(e).__name__})") from None


class Failure(Exception):
    """A study that cannot produce results; ``code`` is the exit code, ``str()`` the one line."""

    code = EXIT_SOLVER

    def __init__(self, message: str, code: int | None = None):
        super().__init__(message)
        if code is not None:
            self.code = code


class Infeasible(Failure):
    """No admissible start for what was asked; the message says what to relax."""

    code = EXIT_INFEASIBLE


class NumericalFailure(Failure):
    """Ipopt or CVODES stopped without a result; the message says what to change."""

    code = EXIT_SOLVER
