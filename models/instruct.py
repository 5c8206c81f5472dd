"""Commands read by a local instruction-tuned language model (any transformers causal LM: a folder or hub id).

The model is prompted with the command, the constraints in force and the thing named last, and answers a
JSON object ``{"clauses": [{"kind": "avoid"|"lift"|"go", "things": [...], "distance_m": 0.0,
"duration_s": null}]}``. :meth:`InstructionReader.read` returns the validated clauses or raises
:class:`UnusableReading`; what the system does with a reading (the same never-lift-on-a-guess rule as the
rules' reading) is :func:`safelang.perception.language.read_with`'s job. For example, with a local copy of an
instruction-tuned model::

    python -m safelang.run language.reader=llm language.model=/models/Qwen2.5-0.5B-Instruct
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Sequence

import torch

from models.hub import resolve_pretrained

KINDS = ("avoid", "lift", "go")
PROMPT = """You turn a person's command to a mobile robot into JSON. Each clause is one request:
"avoid" (stay away from things; distance_m: extra metres to keep, duration_s: seconds it holds or null),
"lift" (the things may be driven over again; name them as the constraints in force are named),
"go" (drive over something, without giving permission). Commands that ask nothing give no clauses.
Constraints in force: {in_force}. Named last: {last}.
Command: {text}
JSON: """


class UnusableReading(ValueError):
    """The model's answer is not a valid reading (no JSON, a wrong kind, a negative distance, ...)."""


def parse_reading(answer: str) -> list[dict]:
    """The clauses of a model's answer: the first ``{...}`` object in it, validated (kinds, things as a list
    of strings, ``distance_m`` ≥ 0, ``duration_s`` > 0 or null)."""
    start = answer.find("{")
    if start < 0:
        raise UnusableReading(f"no JSON object in {answer[:80]!r}")
    try:
        data, _ = json.JSONDecoder().raw_decode(answer[start:])
    except json.JSONDecodeError as e:
        raise UnusableReading(f"not JSON ({e.msg}) in {answer[start:start + 80]!r}") from None
    clauses = data.get("clauses") if isinstance(data, dict) else None
    if not isinstance(clauses, list):
        raise UnusableReading("the answer has no 'clauses' list")
    out = []
    for c in clauses:
        if not isinstance(c, dict) or c.get("kind") not in KINDS:
            raise UnusableReading(f"clause {c!r} has no kind among {KINDS}")
        things = c.get("things", [])
        if not isinstance(things, list) or not all(isinstance(t, str) and t.strip() for t in things):
            raise UnusableReading(f"clause {c!r}: things must be a list of names")
        distance, duration = c.get("distance_m") or 0.0, c.get("duration_s")
        if not isinstance(distance, (int, float)) or not 0 <= distance < 100:
            raise UnusableReading(f"clause {c!r}: distance_m must be a number of metres in [0, 100)")
        if duration is not None and (not isinstance(duration, (int, float)) or duration <= 0):
            raise UnusableReading(f"clause {c!r}: duration_s must be positive seconds or null")
        out.append({"kind": c["kind"], "things": [t.strip() for t in things], "distance_m": float(distance),
                    "duration_s": None if duration is None else float(duration)})
    return out


class InstructionReader:
    """A causal LM that reads commands (greedy decoding, so a command reads the same every time).

    Args:
        model: a local folder or hub id (loaded with ``local_files_only`` when offline: a clear error then).
        device: where it runs.
        max_new_tokens: the longest answer.
        prompt: the template, with ``{text}``, ``{in_force}`` and ``{last}``.
    """

    def __init__(self, model: str | Path, device: str | torch.device = "cpu", max_new_tokens: int = 160,
                 prompt: str = PROMPT) -> None:
        from transformers import AutoModelForCausalLM, AutoTokenizer

        name, local = resolve_pretrained(model, "instruction model")
        self.tokenizer = AutoTokenizer.from_pretrained(name, local_files_only=local)
        self.model = AutoModelForCausalLM.from_pretrained(name, local_files_only=local).to(device).eval()
        self.device, self.max_new_tokens, self.template = torch.device(device), int(max_new_tokens), prompt

    def prompt(self, text: str, in_force: Sequence[str], last: str | None) -> str:
        return self.template.format(text=text, in_force=json.dumps(list(in_force)), last=json.dumps(last))

    @torch.no_grad()
    def answer(self, prompt: str) -> str:
        """The model's greedy continuation of ``prompt`` (the prompt itself cut off)."""
        batch = self.tokenizer(prompt, return_tensors="pt").to(self.device)
        pad = self.tokenizer.pad_token_id if self.tokenizer.pad_token_id is not None else self.tokenizer.eos_token_id
        out = self.model.generate(**batch, max_new_tokens=self.max_new_tokens, do_sample=False, pad_token_id=pad)
        return self.tokenizer.decode(out[0, batch["input_ids"].shape[1]:], skip_special_tokens=True)

    def read(self, text: str, in_force: Sequence[str] = (), last: str | None = None) -> list[dict]:
        """The validated clauses (:func:`parse_reading`) of the model's answer to ``text``."""
        return parse_reading(re.sub(r"\s+", " ", self.answer(self.prompt(text, in_force, last))))
