"""Mutation testing with mutmut: would the fast tests notice a broken line? (Slow: not in CI.)

    python benchmarks/mutation.py [--json out.json] [--no-run] [--recheck] [--sample N] [--jobs 2] [GLOB ...]

GLOBs name mutants (default: the modules the issue asks about — ``solvers.hji.solver*``,
``safelang.safety.*``, ``safelang.config*``, ``models.detectors.owlv2*``); what is mutated and which tests run
is ``[tool.mutmut]`` in pyproject.toml (mutmut runs, for each mutant, the selected tests that execute the
mutated function). Progress is kept in ``mutants/``: a second call checks only what is left; ``--recheck``
checks instead the survivors, time-outs and mutants without tests again (after a test was added);
``--sample N`` checks a seeded random sample of N of each module's unchecked mutants (the rate is then an
estimate: the table's 95 % interval is Wilson's, over the mutants judged). ``--no-run`` only prints the table
of what has been checked so far: per module, mutants killed, survived, timed out, not covered by the
selected tests, and the survival rate ``survived / (killed + survived + timeout)``; the
survivors are listed (``mutmut show NAME`` prints each diff).
"""
from __future__ import annotations

import argparse
import collections
import fnmatch
import json
import math
import random
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ["solvers.hji.solver*", "safelang.safety.*", "safelang.config*", "models.detectors.owlv2*"]


def statuses() -> dict[str, str]:
    """``{mutant name: status}`` from ``mutmut results --all true``."""
    out = subprocess.run(["mutmut", "results", "--all", "true"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout
    pairs = (line.strip().rsplit(": ", 1) for line in out.splitlines() if ": " in line)
    return {name: status for name, status in pairs}


def module(name: str) -> str:
    return name.split(".x_")[0].split(".xǁ")[0]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate ``k / n``."""
    if n == 0:
        return 0.0, 1.0
    p, d = k / n, 1 + z * z / n
    centre, half = (p + z * z / (2 * n)) / d, z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def table(found: dict[str, str], globs: list[str]) -> list[dict]:
    rows = collections.defaultdict(collections.Counter)
    for name, status in found.items():
        if any(fnmatch.fnmatch(name, g) for g in globs):
            rows[module(name)][status] += 1
    out = []
    for mod, c in sorted(rows.items()):
        judged = c["killed"] + c["survived"] + c["timeout"]
        out.append({"module": mod, "mutants": sum(c.values()), "killed": c["killed"], "survived": c["survived"],
                    "timeout": c["timeout"], "no_tests": c["no tests"], "not_checked": c["not checked"],
                    "survival": c["survived"] / judged if judged else None,
                    "survival_ci95": wilson(c["survived"], judged) if judged else None})
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("globs", nargs="*", default=DEFAULT)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-run", action="store_true")
    ap.add_argument("--recheck", action="store_true", help="check survivors, time-outs and untested mutants again")
    ap.add_argument("--sample", type=int, help="check a random sample of this many unchecked mutants per module")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    found = statuses()
    if not args.no_run:
        # mutmut re-runs every mutant a pattern names, judged or not: name only those left to check
        todo = {"survived", "timeout", "no tests"} if args.recheck else {"not checked"}
        names = sorted(n for n, s in found.items() if s in todo and any(fnmatch.fnmatch(n, g) for g in args.globs))
        if args.sample is not None:
            by_module = collections.defaultdict(list)
            for n in names:
                by_module[module(n)].append(n)
            rng = random.Random(args.seed)
            names = sorted(x for group in by_module.values() for x in rng.sample(group, min(args.sample, len(group))))
        print(f"checking {len(names)} mutants")
        if names:
            subprocess.run(["mutmut", "run", "--max-children", str(args.jobs), *names], cwd=ROOT, check=False)
            found = statuses()
    rows = table(found, args.globs)
    print("module | mutants | killed | survived | timeout | no tests | not checked | survival | 95 % interval")
    print("--- | --- | --- | --- | --- | --- | --- | --- | ---")
    for r in rows:
        rate = "–" if r["survival"] is None else f"{100 * r['survival']:.1f}%"
        ci = "–" if r["survival_ci95"] is None else "{:.1f}–{:.1f}%".format(*(100 * x for x in r["survival_ci95"]))
        print(f"{r['module']} | {r['mutants']} | {r['killed']} | {r['survived']} | {r['timeout']} | {r['no_tests']} | "
              f"{r['not_checked']} | {rate} | {ci}")
    survivors = sorted(n for n, s in found.items() if s == "survived" and any(fnmatch.fnmatch(n, g) for g in args.globs))
    print(f"\nsurvivors ({len(survivors)}):" + "".join(f"\n  {n}" for n in survivors))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "survivors": survivors}, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    sys.exit(main())
