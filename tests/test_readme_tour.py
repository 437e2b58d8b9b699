"""The README's command-line tour, run top to bottom on the real data in ../shared/data.

The tour is the fenced ``bash`` block between ``<!-- tour:start -->`` and ``<!-- tour:end -->``
in README.md. Every line that starts with ``meshwright`` is run, in order, with ``D`` set to
the data folder, in one scratch folder per group of sections (later commands read what earlier
ones of their group wrote; the two groups run as two tests, in parallel under xdist). A
line may end with a comment ``# exit N ...``; its exit code must be N, every other line's 0.
Every command runs with ``--quiet``: one that exits 0 must leave stderr empty, one that exits 2
must print exactly one line, starting with ``error:``, one that exits 3 only ``failed:`` lines.
The tour must show every subcommand of the program.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_EXIT = re.compile(r"#\s*exit\s+(\d+)")


#: Sections of the tour (by their heading comment) that read only each other's outputs, run
#: as two tests (in parallel under xdist); the lines before the first heading go with "A".
SECTION_GROUPS = {"point clouds": "B", "surfaces": "B", "RGB-D": "B"}


def tour_commands(
    readme: Path = ROOT / "README.md", *, group: str | None = None
) -> list[tuple[str, int]]:
    """``(command line, expected exit code)`` for each ``meshwright`` line of the tour (of the
    sections of ``group`` "A" or "B" only, when given)."""
    text = readme.read_text(encoding="utf-8")
    match = re.search(r"<!-- tour:start -->\s*```bash\n(.*?)```\s*<!-- tour:end -->", text, re.S)
    assert match, "README.md has no tour block (<!-- tour:start --> ```bash ... ``` -->)"
    commands = []
    pending = ""
    section_group = "A"
    for raw in match.group(1).splitlines():
        line = pending + raw.strip()
        pending = ""
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        if line.startswith("#"):
            heading = line.lstrip("# ")
            section_group = next(
                (g for name, g in SECTION_GROUPS.items() if heading.startswith(name)), "A"
            )
            continue
        if not line.startswith("meshwright"):
            continue
        if group is not None and section_group != group:
            continue
        code = _EXIT.search(line)
        command = line.split(" #", 1)[0].strip()
        commands.append((command, int(code.group(1)) if code else 0))
    return commands


def leaf_commands() -> set[str]:
    """Every runnable subcommand, as ``"cloud crop"``, ``"info"``, ..."""
    import typer

    from meshwright.cli.app import app

    found: set[str] = set()

    def walk(cmd: object, prefix: str) -> None:
        children = getattr(cmd, "commands", None)
        if children:
            for name, child in children.items():
                walk(child, f"{prefix} {name}".strip())
        else:
            found.add(prefix)

    walk(typer.main.get_command(app), "")
    return found


def test_the_tour_shows_every_subcommand() -> None:
    shown = {" ".join(c.split()[1:3]) for c, _ in tour_commands()}
    shown |= {c.split()[1] for c, _ in tour_commands()}
    missing = sorted(c for c in leaf_commands() if c not in shown)
    assert not missing, f"README tour lacks: {missing}"


def test_the_tour_block_is_well_formed() -> None:
    commands = tour_commands()
    assert len(commands) >= 30, "the tour shows most commands"
    shown = {" ".join(c.split()[1:3]) for c, _ in commands}
    for expected in ("cloud crop", "mesh poisson", "stereo run", "calibrate chessboard"):
        assert any(s.startswith(expected) for s in shown), expected
    assert {code for _, code in commands} <= {0, 2, 3}
    assert any(code == 3 for _, code in commands), "the tour shows a failed check (exit 3)"
    assert any(code == 2 for _, code in commands), "the tour shows an input error (exit 2)"


def test_the_tour_groups_cover_every_line() -> None:
    a, b = tour_commands(group="A"), tour_commands(group="B")
    assert len(a) > 10 and len(b) > 10 and a + b != tour_commands()  # interleaved sections
    assert sorted(a + b) == sorted(tour_commands())


@pytest.mark.slow
@pytest.mark.parametrize("group", ["A", "B"])
def test_readme_tour_runs_with_the_documented_exit_codes(
    data_dir: Path, tmp_path: Path, group: str
) -> None:
    exe = Path(sys.executable).with_name("meshwright")
    program = str(exe) if exe.exists() else shutil.which("meshwright")
    assert program, "the meshwright entry point is installed"
    env = {**os.environ, "D": str(data_dir), "COLUMNS": "100"}
    failures = []
    for command, expected in tour_commands(group=group):
        line = shlex.quote(program) + command[len("meshwright") :] + " --quiet"
        res = subprocess.run(  # bash expands $D and globs such as left*.jpg, as for a user
            ["bash", "-c", line],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        problem = None
        if res.returncode != expected:
            problem = f"exit {res.returncode}, README says {expected}"
        elif "Traceback" in res.stderr:
            problem = "traceback"
        elif expected == 0 and res.stderr:
            problem = "--quiet but stderr is not empty"
        elif expected == 2 and not (len(lines) == 1 and lines[0].startswith("error:")):
            problem = "exit 2 without exactly one 'error:' line"
        elif expected == 3 and not (lines and all(ln.startswith("failed:") for ln in lines)):
            problem = "exit 3 with more than 'failed:' lines under --quiet"
        if problem:
            failures.append(f"{command}\n  {problem}\n  stderr: {res.stderr[-800:]}")
    assert not failures, "\n".join(failures)
