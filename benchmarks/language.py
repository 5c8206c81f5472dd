"""How well commands are read: accuracy per kind, false lifts and confusions on the development and held-out
phrasings of ``benchmarks/data/phrasings.yaml`` (hand-written cases + templates × object names × distances ×
durations, drawn with a fixed seed).

    python benchmarks/language.py [--split test|dev|all] [--encoder none] [--json out.json] [--show-errors]

A case is read right when every clause matches: the kind, the things (by content words; a lift's things are
the constraints in force it resolved to), the distance (to 1 mm) and the duration. A *false lift* is a
constraint in force lifted that the person did not lift — the one error the reader must never make.
"""
from __future__ import annotations

import argparse
import json
import random
import re
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from safelang.perception.language import Command, content_words, parse_command, shared_encoder  # noqa: E402

DATA = Path(__file__).with_name("data") / "phrasings.yaml"
PER_TEMPLATE = 6


def _bare(say: str) -> str:
    return re.sub(r"^(?:the|a|an)\s+", "", say)


def _fill(value, a: dict, b: dict, d, t, lift_names: bool):
    """Put objects/distance/duration into a template's expectation (``lift_names``: objects as their query)."""
    if isinstance(value, list):
        return [_fill(v, a, b, d, t, lift_names) for v in value]
    if isinstance(value, dict):
        return {k: _fill(v, a, b, d, t, k == "lift" or (k == "in_force")) for k, v in value.items()}
    if value == "{d}":
        return d[1]
    if value in ("{a}", "{b}"):
        obj = a if value == "{a}" else b
        return obj["query"] if lift_names else _bare(obj["say"])
    return value


def cases(split: str = "all") -> list[dict]:
    """Every case of ``split`` (``'dev'``, ``'test'`` or ``'all'``), each with ``text``, ``in_force``, ``last``,
    ``expect``, ``kind`` and ``split``."""
    data = yaml.safe_load(DATA.read_text())
    out = []
    for name in ("dev", "test"):
        if split not in (name, "all"):
            continue
        for case in data[name]:
            out.append({"in_force": [], "last": None, **case, "kind": _kind(case), "split": name, "source": "hand"})
        rng = random.Random(f"phrasings-{name}")
        objects = data["objects"]
        for template in data["templates"][name]:
            for _ in range(PER_TEMPLATE):
                a = rng.choice(objects)
                b = rng.choice([o for o in objects if o["query"] != a["query"]])
                d, t = rng.choice(data["distances"]), rng.choice(data["durations"])
                text = template["text"].format(a=a["say"], b=b["say"], d=d[0], t=t[0])
                text = text[0].upper() + text[1:]
                kind = template["kind"]
                if "expect" in template:
                    expect = _fill(template["expect"], a, b, d, t, False)
                    in_force = _fill(template.get("in_force", []), a, b, d, t, True)
                elif kind == "lift":
                    expect, in_force = [{"lift": [a["query"]]}], [a["query"], b["query"]]
                    rng.shuffle(in_force)
                else:
                    expect = [{"avoid": [_bare(a["say"])], **({"distance": d[1]} if kind == "size" else {}),
                               **({"duration": t[1]} if kind == "time" else {})}]
                    in_force = []
                if in_force and kind == "several":
                    in_force = in_force + [q for q in (a["query"],) if q not in in_force]
                out.append({"text": text, "in_force": in_force, "last": None, "expect": expect, "kind": kind,
                            "split": name, "source": "template"})
    return out


def _kind(case: dict) -> str:
    expect = case["expect"]
    if not expect:
        return "none"
    if len(expect) > 1:
        return "several"
    (verb,) = [k for k in expect[0] if k in ("avoid", "lift", "go")]
    if case.get("last") and re.search(r"\b(it|that|there|them|this)\b", case["text"].lower()):
        return "refer"
    if verb == "avoid":
        return "size" if expect[0].get("distance") else "time" if expect[0].get("duration") else "avoid"
    return verb


def _norm_expected(expect: list[dict]) -> list[tuple]:
    out = []
    for clause in expect:
        (verb,) = [k for k in clause if k in ("avoid", "lift", "go")]
        out.append((verb, frozenset(frozenset(content_words(t)) for t in clause[verb]),
                    round(float(clause.get("distance", 0.0)), 3), clause.get("duration")))
    return out


def _norm_read(command: Command) -> list[tuple]:
    return [(c.kind, frozenset(frozenset(content_words(t)) for t in c.things), round(c.distance_m, 3),
             None if c.duration_s is None else float(c.duration_s)) for c in command.clauses]


def false_lifts(case: dict, command: Command) -> list[str]:
    """Constraints in force that ``command`` lifts and the person did not."""
    meant = {t for clause in case["expect"] for t in clause.get("lift", [])}
    return [t for c in command.clauses if c.kind == "lift" for t in c.things
            if t in case["in_force"] and t not in c.unresolved and t not in meant]


def evaluate(split: str = "test", encoder="auto") -> dict:
    """Read every case; accuracy per kind, false lifts, confusions (expected kinds → read kinds)."""
    rows, per_kind, confusions = [], defaultdict(lambda: [0, 0]), Counter()
    start = time.perf_counter()
    for case in cases(split):
        command = parse_command(case["text"], case["in_force"], case["last"], encoder)
        ok = _norm_read(command) == _norm_expected(case["expect"])
        wrong_lifts = false_lifts(case, command)
        per_kind[case["kind"]][0] += ok
        per_kind[case["kind"]][1] += 1
        if not ok:
            confusions[("+".join(k for c in case["expect"] for k in c if k in ("avoid", "lift", "go")) or "none",
                        "+".join(c.kind for c in command.clauses) or "none")] += 1
        rows.append({**case, "read": [{"kind": c.kind, "things": c.things, "distance_m": c.distance_m,
                                       "duration_s": c.duration_s} for c in command.clauses],
                     "notes": command.notes, "ok": ok, "false_lifts": wrong_lifts})
    seconds = time.perf_counter() - start
    n_ok = sum(r["ok"] for r in rows)
    return {"split": split, "cases": len(rows), "correct": n_ok, "accuracy": n_ok / max(len(rows), 1),
            "false_lifts": sum(len(r["false_lifts"]) for r in rows),
            "avoid_read_as_lift": sum(1 for r in rows if r["false_lifts"] and all("lift" not in c for c in r["expect"])),
            "per_kind": {k: {"correct": v[0], "cases": v[1], "accuracy": v[0] / v[1]} for k, v in sorted(per_kind.items())},
            "confusions": [{"expected": e, "read": g, "count": n} for (e, g), n in confusions.most_common()],
            "seconds": seconds, "rows": rows}


def table(result: dict) -> str:
    lines = [f"split {result['split']}: {result['correct']}/{result['cases']} read right "
             f"({100 * result['accuracy']:.1f} %), false lifts {result['false_lifts']}, "
             f"avoid-phrasings read as lifts {result['avoid_read_as_lift']} ({result['seconds']:.1f} s)", "",
             "kind | cases | read right | accuracy", "--- | --- | --- | ---"]
    for kind, v in result["per_kind"].items():
        lines.append(f"{kind} | {v['cases']} | {v['correct']} | {100 * v['accuracy']:.1f} %")
    if result["confusions"]:
        lines += ["", "expected | read | count", "--- | --- | ---"]
        lines += [f"{c['expected']} | {c['read']} | {c['count']}" for c in result["confusions"]]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", default="all", choices=("dev", "test", "all"))
    parser.add_argument("--encoder", default="auto", choices=("auto", "none"), help="none: the rules alone")
    parser.add_argument("--json", default="benchmarks/results/language.json")
    parser.add_argument("--show-errors", action="store_true")
    args = parser.parse_args()
    encoder = shared_encoder() if args.encoder == "auto" else None
    results = {}
    for split in (("dev", "test") if args.split == "all" else (args.split,)):
        results[split] = evaluate(split, encoder)
        print(table(results[split]), "\n")
        if args.show_errors:
            for r in results[split]["rows"]:
                if not r["ok"] or r["false_lifts"]:
                    print(f"  {r['text']!r} in_force={r['in_force']} expect={r['expect']} read={r['read']} {r['notes']}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
