"""scanbatch as a Unix command: errors and warnings on stderr in one line each, or inside the JSON document
with ``--json``; click's usage errors said the same way; no binary data to a terminal; quiet on a closed pipe."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shlex
import sys
from collections.abc import Callable
from typing import IO, Any, NoReturn

import click

from scanbatch.errors import EXIT_DAMAGED, EXIT_PIPE_CLOSED, EXIT_USAGE, Interrupted, ScanbatchError

_JSON = "scanbatch.json"  # click context meta: the stream the --json document goes to
_WARNINGS = "scanbatch.warnings"  # and the warnings collected for it
_ARGV = "scanbatch.argv"  # the command line as given


def _meta() -> dict[str, Any]:
    ctx = click.get_current_context(silent=True)
    return ctx.meta if ctx is not None else {}


def command_line() -> str:
    """The command line this run was given, quoted as a shell would need it (for reports)."""
    return shlex.join(_meta().get(_ARGV, ["scanbatch"]))


def json_mode(err: bool) -> None:
    """``--json``: from now on warnings and errors go into one JSON document, on stderr if ``err`` else stdout.

    The stream it goes to then carries that document only, so ``json.load`` and ``jq`` always read it.
    """
    _meta()[_JSON] = err


def warn(message: str) -> None:
    """``scanbatch: warning: MESSAGE`` on stderr, or a line of the JSON document's ``warnings``."""
    meta = _meta()
    if _JSON in meta:
        meta.setdefault(_WARNINGS, []).append(message)
    else:
        click.echo(f"scanbatch: warning: {message}", err=True)


def emit_json(document: dict[str, Any], error: str | None = None, exit_code: int = 0) -> None:
    """Print the JSON document with the warnings collected so far, the error (or null) and the exit code."""
    meta = _meta()
    document = document | {"warnings": meta.pop(_WARNINGS, []), "error": error, "exit_code": exit_code}
    click.echo(json.dumps(document, indent=2), err=bool(meta.get(_JSON)))


def fail(message: str, code: int) -> NoReturn:
    """End the command: ``scanbatch: error: MESSAGE`` on stderr (with ``--json`` an error document too)."""
    meta = _meta()
    if _JSON in meta:
        emit_json({}, message, code)
    if not meta.get(_JSON):  # stderr is not the JSON document's stream
        click.echo(f"scanbatch: error: {message}", err=True)
    sys.exit(code)


def pipe_closed() -> NoReturn:
    """The reader of stdout went away (``| head``): stop quietly, as ``cat`` does, with 128 + SIGPIPE.

    stdout is pointed at /dev/null first, so that Python's final flush does not complain about the pipe.
    """
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    sys.exit(EXIT_PIPE_CLOSED)


def refuse_terminals(input_path: str, output_path: str, stdin: IO | None = None, stdout: IO | None = None) -> None:
    """``-`` for OUTPUT at a terminal would print a recording's raw bytes on it, and ``-`` for INPUT would wait
    for one typed in: refuse both, as the mcap CLI does."""
    stdin, stdout = stdin or sys.stdin, stdout or sys.stdout
    if output_path == "-" and _isatty(stdout):
        raise ScanbatchError(
            "OUTPUT is - but stdout is a terminal: binary output can screw up your terminal; "
            "redirect it to a file or pipe, or give OUTPUT a file name"
        )
    if input_path == "-" and _isatty(stdin):
        raise ScanbatchError("INPUT is - but stdin is a terminal: pipe a recording in, or give INPUT a file name")


def _isatty(stream: IO) -> bool:
    try:
        return stream.isatty()
    except (ValueError, AttributeError):  # closed, or no file behind it
        return False


class ScanbatchGroup(click.Group):
    """click's group, with click's own usage errors (a missing argument, an unknown option, a bad choice) said
    as scanbatch says its own: one line, ``scanbatch: error: ...``, exit 2, and which ``--help`` to read."""

    def main(  # type: ignore[override]
        self,
        args: Any = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as err:
            fail(usage_message(err), EXIT_USAGE)
        except click.ClickException as err:
            fail(err.format_message(), err.exit_code)
        except click.Abort:  # Ctrl-C while click was parsing
            stop = Interrupted()
            fail(f"interrupted ({stop.name}); nothing was written", stop.exit_code)
        except BrokenPipeError:  # --help or --version into a closed pipe
            pipe_closed()
        sys.exit(code if isinstance(code, int) else 0)

    def make_context(self, info_name: str | None, args: list[str], parent: Any = None, **extra: Any) -> Any:
        argv = [info_name or "scanbatch", *args]
        ctx = super().make_context(info_name, args, parent, **extra)
        ctx.meta[_ARGV] = argv
        return ctx


def usage_message(err: click.UsageError) -> str:
    """click's message on one line, lower-cased as scanbatch's own, with the command whose --help explains it."""
    message = " ".join(err.format_message().split()).rstrip(".")
    message = message[:1].lower() + message[1:]
    command = err.ctx.command_path if err.ctx is not None else "scanbatch"
    return f"{message} (see '{command} --help')"


def handles_errors(command: Callable) -> Callable:
    """Turn every failure a user can cause into one line on stderr and a documented exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ScanbatchError as err:
            fail(str(err), err.exit_code)
        except (KeyboardInterrupt, Interrupted) as err:
            _interrupted(err if isinstance(err, Interrupted) else Interrupted())
        except BrokenPipeError:  # whoever read stdout stopped reading (`| head`)
            pipe_closed()
        except PermissionError as err:
            fail(f"{err.filename or 'a file'}: permission denied", EXIT_USAGE)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            fail(f"{where}{err.strerror or err}", EXIT_DAMAGED)
        except Exception as err:
            behind = err.__cause__ or err.__context__  # a signal met inside an import (__set_name__) comes wrapped
            if isinstance(behind, (KeyboardInterrupt, Interrupted)):
                _interrupted(behind if isinstance(behind, Interrupted) else Interrupted())
            if os.environ.get("SCANBATCH_DEBUG"):
                raise
            fail(f"internal error ({type(err).__name__}: {err}); SCANBATCH_DEBUG=1 shows where", EXIT_DAMAGED)

    return wrapper


def _interrupted(stop: Interrupted) -> NoReturn:
    if stop.kept:  # the interrupt came after the rename: say what is whole
        click.echo(f"scanbatch: {' and '.join(stop.kept)} complete before the interrupt, and kept", err=True)
    fail(f"interrupted ({stop.name}); {stop.detail or 'nothing is left half-written'}", stop.exit_code)
