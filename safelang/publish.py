"""Tables in the documentation are written by the commands that measure them, never pasted.

A table lives in a page (``README.md``, ``docs/*.md``) between ``<!-- NAME -->`` and ``<!-- /NAME -->``;
:func:`write_block` puts a command's output there with a header line naming the command, the date and the
machine. The study command writes its own blocks (``python -m safelang.study table1 --docs``); any other
command's printed table goes in with

    python -m safelang.publish docs/benchmarks.md mppi -- python benchmarks/mppi.py --json out.json

which runs the command and writes what it printed on stdout into the block ``mppi`` of that page (the block
must exist: a page says where its tables go). :func:`blocks` reads them back (``tests/test_docs.py`` checks
that every block names its command). ``python -m safelang.publish --constraints`` prints the installed
versions as a pip constraints file (``constraints.txt``, which ``pip install -e . -c constraints.txt`` takes).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import shlex
import subprocess
import sys
from pathlib import Path

HEADER = re.compile(r"^`(?P<command>[^`]+)` — (?P<date>\d{4}-\d{2}-\d{2}), (?P<machine>.+) \(written by the command\):$")
"""The first line of a block: the command in backticks, the date and the machine it ran on."""

_BLOCK = re.compile(r"<!-- (?P<name>[\w:.-]+) -->\n(?P<body>.*?)<!-- /(?P=name) -->", re.S)


def machine() -> str:
    """What the measurement ran on, in words: CPU model and core count, OS and architecture, torch and Python."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import torch

        gpu = f", {torch.cuda.get_device_name()}" if torch.cuda.is_available() else ""
        versions = f"torch {torch.__version__}{gpu}"
    except ImportError:
        versions = "no torch"
    return (f"{os.cpu_count()} × {cpu} ({platform.system()} {platform.machine()}), {versions}, "
            f"Python {platform.python_version()}")


def header(command: str, date: datetime.date | None = None) -> str:
    """The block's first line for ``command`` run on ``date`` (today) on this :func:`machine`."""
    return f"`{command}` — {(date or datetime.date.today()).isoformat()}, {machine()} (written by the command):"


def blocks(text: str) -> dict[str, str]:
    """The marker blocks of a page's ``text``: name → body (the lines between the markers)."""
    return {m["name"]: m["body"] for m in _BLOCK.finditer(text)}


def write_block(page: str | Path, name: str, text: str, command: str) -> None:
    """Replace the block ``name`` of ``page`` with :func:`header` of ``command`` and ``text`` (markdown). The
    page must hold the block's markers (:class:`SystemExit` with one line otherwise)."""
    page = Path(page)
    body = page.read_text()
    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    if start not in body or end not in body.split(start, 1)[-1]:
        raise SystemExit(f"error: {page} has no {start} ... {end} markers")
    head, rest = body.split(start, 1)
    page.write_text(f"{head}{start}\n{header(command)}\n\n{text.strip()}\n{end}{rest.split(end, 1)[1]}")


KEY_PACKAGES = ("torch", "numpy", "mujoco", "transformers", "opencv-python-headless", "pytorch-kinematics",
                "hydra-core")
"""The versions :func:`measured_on` names; :func:`constraints` has them all."""


def measured_on() -> str:
    """One line a benchmark prints first: the :func:`machine` and the key packages' versions."""
    from importlib.metadata import PackageNotFoundError, version

    def pin(name: str) -> str:
        try:
            return f"{name}=={version(name)}"
        except PackageNotFoundError:
            return f"{name} (not installed)"

    return (f"measured on {machine()}; {' '.join(pin(n) for n in KEY_PACKAGES)} "
            f"(every version: python -m safelang.publish --constraints)")


def constraints() -> str:
    """Every installed distribution but this project, ``name==version`` a line, sorted: a pip constraints file."""
    from importlib.metadata import distributions

    pins = {d.metadata["Name"].lower(): d.version for d in distributions() if d.metadata["Name"]}
    pins.pop("safelang", None)
    return "".join(f"{name}=={version}\n" for name, version in sorted(pins.items()))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--constraints"]:
        sys.stdout.write(constraints())
        return
    if "--" not in argv:
        raise SystemExit("usage: python -m safelang.publish PAGE BLOCK -- COMMAND [ARG ...]")
    split = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("page", type=Path)
    ap.add_argument("block")
    args = ap.parse_args(argv[:split])
    command = argv[split + 1:]
    if not command:
        raise SystemExit("error: no command after --")
    if not args.page.is_file():
        raise SystemExit(f"error: {args.page} does not exist")
    done = subprocess.run(command, stdout=subprocess.PIPE, text=True)
    sys.stdout.write(done.stdout)
    if done.returncode != 0:
        raise SystemExit(f"error: {shlex.join(command)} exited with {done.returncode}; {args.page} unchanged")
    shown = ["python" if Path(c).name.startswith("python") and k == 0 else c for k, c in enumerate(command)]
    # brackets are text here, not markdown references; a benchmark's first line is a paragraph of its own
    lines = done.stdout.strip().replace("[", "\\[").splitlines()
    if lines and lines[0].startswith("measured on "):
        lines = [f"*{lines[0]}*", "", *lines[1:]]
    write_block(args.page, args.block, "\n".join(lines), shlex.join(shown))
    print(f"wrote block {args.block} of {args.page}")


if __name__ == "__main__":
    main()
