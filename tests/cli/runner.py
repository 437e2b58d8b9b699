"""Run the ``meshwright`` command line in this process (faster than a subprocess), as a user
meets it: the exit code and what went to stdout and stderr."""

from __future__ import annotations

import pytest

from meshwright.cli.app import main


def run(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    """Run ``meshwright ARGS``; returns (exit code, stdout, stderr)."""
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err
