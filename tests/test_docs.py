"""The documentation as a newcomer meets it: every ``python -m`` command in README.md and docs/ is one the
config schema accepts, every table between markers names the command that wrote it, and the README stays short
and speaks of the software alone."""
from __future__ import annotations

import importlib.util
import itertools
import re
import shlex
import sys
from pathlib import Path

import pytest

from safelang import publish
from safelang.config import ConfigError, compose, validate

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
HYDRA_COMMANDS = {"safelang.run", "safelang.record", "safelang.study", "safelang.pretrain", "safelang.ros_sim"}
"""The modules whose ``key=value`` arguments are config overrides."""


def commands(text: str) -> list[str]:
    """Every ``python -m …`` command of a page: the lines of its code blocks (``\\`` continuations joined,
    ``#`` comments and a trailing ``&`` dropped) and its inline code spans."""
    found, fence = [], False
    lines = text.splitlines()
    k = 0
    while k < len(lines):
        line = lines[k]
        if line.lstrip().startswith("```"):
            fence = not fence
        elif fence:
            while line.rstrip().endswith("\\") and k + 1 < len(lines):
                k += 1
                line = line.rstrip()[:-1].rstrip() + " " + lines[k].strip()
            code = line.split(" #")[0].strip().rstrip("&").strip()
            if code.startswith("python -m "):
                found.append(code)
        else:
            found += [m.strip() for m in re.findall(r"`(python -m [^`]+)`", line)]
        k += 1
    return found


def overrides(command: str) -> tuple[str, list[list[str]]]:
    """The module a command runs and each combination of its config overrides (a Hydra sweep's ``a,b``
    values expanded; ``hydra…`` keys left to Hydra)."""
    words = shlex.split(command)
    module = words[2]
    args = [w for w in words[3:] if "=" in w and not w.startswith("-") and not w.startswith("hydra")]
    choices = []
    for a in args:
        key, value = a.split("=", 1)
        plain = not any(c in value for c in "[{'\"")
        choices.append([f"{key}={v}" for v in value.split(",")] if plain and "," in value else [a])
    return module, [list(c) for c in itertools.product(*choices)]


def documented() -> list[tuple[str, str]]:
    return [(p.relative_to(ROOT).as_posix(), c) for p in PAGES for c in commands(p.read_text())]


def test_the_extractor_finds_block_lines_continuations_and_inline_spans():
    text = ("run `python -m safelang.run seed=1` here\n```bash\npython -m safelang.run a=1 \\\n    b=2   # why\n"
            "python -m safelang.ros_sim --ros 2 config=hardware &\nls\n```\n")
    assert commands(text) == ["python -m safelang.run seed=1", "python -m safelang.run a=1 b=2",
                              "python -m safelang.ros_sim --ros 2 config=hardware"]
    assert overrides("python -m safelang.run -m config=sim_hallway,hardware seed=0,1 hydra.run.dir=x")[1] == [
        ["config=sim_hallway", "seed=0"], ["config=sim_hallway", "seed=1"], ["config=hardware", "seed=0"],
        ["config=hardware", "seed=1"]]


@pytest.mark.parametrize("page,command", documented(), ids=lambda x: x if len(x) < 60 else x[:57] + "...")
def test_every_documented_command_runs_a_module_with_overrides_the_schema_accepts(page, command):
    module, combinations = overrides(command)
    assert importlib.util.find_spec(module) is not None, f"{page}: {command}: no module {module}"
    if module not in HYDRA_COMMANDS:
        return
    for combination in combinations:
        try:
            validate(compose(*combination), here=False)      # its files, CUDA and ROS are the reader's machine's
        except ConfigError as e:
            raise AssertionError(f"{page}: {command}: {e}") from None


def test_the_pages_hold_commands_to_check():
    assert len(documented()) > 40


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_table_between_markers_names_the_command_that_wrote_it(page):
    for name, body in publish.blocks(page.read_text()).items():
        first = body.strip().splitlines()[0]
        m = publish.HEADER.match(first)
        assert m, f"{page.name} block {name}: its first line names no command: {first!r}"
        words = shlex.split(m["command"])
        assert words[0] == "python", f"{page.name} block {name}: {m['command']}"
        target = words[2] if words[1] == "-m" else words[1]
        found = importlib.util.find_spec(target) if words[1] == "-m" else (ROOT / target).is_file()
        assert found, f"{page.name} block {name}: {target} does not exist"


def test_a_block_is_replaced_with_the_command_date_and_machine(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("a\n<!-- t -->\nold\n<!-- /t -->\nb\n")
    publish.main([str(page), "t", "--", sys.executable, "-c",
                  "print('measured on here'); print('x | y'); print('--- | ---'); print(\"read=['a'] ['b']\")"])
    text = page.read_text()
    body = publish.blocks(text)["t"]
    assert "old" not in text and text.startswith("a\n") and text.endswith("b\n") and "x | y" in body
    assert "*measured on here*\n\nx | y" in body           # a benchmark's first line stays out of its table
    assert "read=\\['a'] \\['b']" in body                  # brackets are text, not markdown references
    m = publish.HEADER.match(body.splitlines()[0])
    assert m and m["command"].startswith("python -c") and "Python" in m["machine"]
    with pytest.raises(SystemExit, match="no <!-- u -->"):
        publish.write_block(page, "u", "z", "python -c 1")
    with pytest.raises(SystemExit, match="exited with 3"):
        publish.main([str(page), "t", "--", sys.executable, "-c", "raise SystemExit(3)"])
    assert "x | y" in page.read_text()                     # a failed command leaves the page as it was


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


PROCESS = re.compile(r"\bissues?\b|\bsessions?\b|\bwork items?\b|\brounds? of\b|\b(?:an|this|earlier|last|previous) "
                     r"stop\b|\(added with|\(changed:|\bclosing note", re.I)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_pages_speak_of_the_software_not_of_how_it_was_made(page):
    hits = [line for line in page.read_text().splitlines() if PROCESS.search(line)]
    assert not hits, hits[:5]
