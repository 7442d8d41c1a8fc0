"""Start-up: each command imports only what it needs (their times are measured in bench/run.py, not here), and an
interrupt while the arguments are parsed ends as every interrupt does."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "rosbags", "matplotlib", "mcap", "yaml", "lz4", "zstandard")
_IMPORTS = """
import sys
sys.argv = ["scanbatch", *ARGS]
from scanbatch.console import main
try:
    main()
except SystemExit:
    pass
print(sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY)), file=sys.stderr)
"""


def _heavy(*args: str) -> list[str]:
    code = f"ARGS = {list(args)!r}; HEAVY = {HEAVY!r}\n{_IMPORTS}"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    return eval(done.stderr.strip().splitlines()[-1])  # the list printed last


def test_help_imports_nothing_heavy():
    assert _heavy("--help") == []
    assert _heavy("--version") == []
    # a command's help loads its option choices (the recording families' table), not its work
    assert set(_heavy("filter", "--help")) <= {"lz4", "zstandard"}


def test_check_needs_no_recording_library(tmp_path):
    chain = tmp_path / "c.yaml"
    chain.write_text("scan_filter_chain:\n- name: r\n  type: laser_filters/LaserScanRangeFilter\n")
    assert set(_heavy("check", str(chain))) <= {"numpy", "yaml"}


_PARSE_INTERRUPTED = """
import os, signal, sys
import click
real = click.Command.parse_args
def parse_args(self, ctx, args):
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while click parses the arguments
    return real(self, ctx, args)
click.Command.parse_args = parse_args
sys.argv = ["scanbatch", "check", "chain.yaml"]
from scanbatch.console import main
main()
"""


@pytest.mark.parametrize("where", ["group", "command"])
def test_ctrl_c_while_parsing_is_one_line_and_130(tmp_path, where):
    code = _PARSE_INTERRUPTED if where == "command" else _PARSE_INTERRUPTED.replace("click.Command", "click.Group")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 128 + signal.SIGINT, done.stderr
    assert done.stderr == "scanbatch: error: interrupted (SIGINT); nothing is left half-written\n", done.stderr
    assert "Aborted" not in done.stderr


_SIGNAL_IN_FINALISER = """
import os, signal, sys, time
import click
real = click.Command.invoke
def invoke(self, ctx):
    class Finalised:
        def __del__(self):  # where the signal lands: Python prints and drops an exception raised here
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)  # the handler runs here, inside the finaliser
    Finalised()
    time.sleep(5)  # the resent signal ends the run well before this
    return real(self, ctx)
click.Command.invoke = invoke
sys.argv = ["scanbatch", "check", "chain.yaml"]
from scanbatch.console import main
main()
"""


def test_a_signal_inside_a_finaliser_still_ends_the_run(tmp_path):
    """A signal raised while Python runs a finaliser (or a weak reference's callback, as the garbage collector
    does anywhere) would be printed as "Exception ignored" with a traceback and lost: it is sent again."""
    (tmp_path / "chain.yaml").write_text("scan_filter_chain: []\n")
    done = subprocess.run(
        [sys.executable, "-c", _SIGNAL_IN_FINALISER], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 128 + signal.SIGTERM, done.stderr
    assert done.stderr == "scanbatch: error: interrupted (SIGTERM); nothing is left half-written\n", done.stderr
