"""Language constraints: what the commands so far have added, sized, scoped in time and lifted.

:class:`LanguageConstraints` applies each command as :mod:`safelang.perception.commands` reads it — never
lifting on a guess — and keeps every constraint (:class:`Constraint`) with when it was added and lifted; the
predictor detects what is in force and the ground truth (:mod:`safelang.metrics`) judges by the same words.
"""
from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

from safelang.perception.commands import (MAX_COMMAND_CHARS, Command, command_queries, content_words, names,
                                          parse_command, read_with, refers_to, shared_encoder)

__all__ = ["Command", "Constraint", "LanguageConstraints", "MAX_COMMAND_CHARS", "command_queries", "content_words",
           "names", "parse_command", "read_with", "refers_to", "shared_encoder"]

log = logging.getLogger(__name__)


@dataclass
class Constraint:
    """A language constraint: the detector ``query``, when it was added and lifted [s] (``removed_t``
    ``None``: still in force), the extra ``distance_m`` to keep from it, and ``until_t``, when it lifts
    itself (``None``: when told)."""

    query: str
    added_t: float
    removed_t: float | None = None
    distance_m: float = 0.0
    until_t: float | None = None

    def in_force(self, t: float) -> bool:
        end = min(x for x in (self.removed_t, self.until_t, float("inf")) if x is not None)
        return self.added_t <= t + 1e-9 and t < end - 1e-9

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class LanguageConstraints:
    """All commands so far and the constraints they add, size, scope and lift; :meth:`add` returns the new
    queries."""

    commands: list[tuple[float, str]] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    encoder: object = "auto"           # the sentence encoder of :func:`parse_command` ('auto', None, a TextEmbedder)
    reader: object = None              # an instruction-tuned reader (:class:`models.instruct.InstructionReader`)
    last: str | None = None            # the thing named last: what "it" means in the next command

    @property
    def queries(self) -> list[str]:
        """The queries of the constraints not lifted (expired ones included until :meth:`in_force` is asked)."""
        return [c.query for c in self.constraints if c.removed_t is None]

    def in_force(self, t: float) -> list[Constraint]:
        """The constraints in force at ``t`` [s]; one whose time is up is closed (``removed_t = until_t``)."""
        for c in self.constraints:
            if c.removed_t is None and c.until_t is not None and t >= c.until_t - 1e-9:
                c.removed_t = c.until_t
                self._note(f"{c.query!r} lifted at its time limit t={c.until_t:.1f}s")
        return [c for c in self.constraints if c.in_force(t)]

    def read(self, text: str, t: float = 0.0) -> Command:
        """What ``text`` would ask at ``t`` [s] given what is in force (nothing is changed)."""
        in_force = list(dict.fromkeys(c.query for c in self.in_force(t)))
        if self.reader is not None:
            return read_with(self.reader, text, in_force, self.last, self.encoder)
        return parse_command(text, in_force, self.last, self.encoder)

    def add(self, text, t: float = 0.0) -> list[str]:
        """Record a command given at time ``t`` [s] and do what each of its clauses asks; returns the new
        detector queries. Malformed input is never raised: text that is not a string, is empty, names nothing
        usable or is longer than :data:`MAX_COMMAND_CHARS` is kept in :attr:`messages` with what was done
        about it (and logged)."""
        if not isinstance(text, str):
            self._note(f"command {text!r} at t={t:.1f}s is not text; ignored")
            return []
        if not text.strip():
            self._note(f"empty command at t={t:.1f}s; ignored")
            return []
        text = " ".join(text.split())
        if len(text) > MAX_COMMAND_CHARS:
            self._note(f"command at t={t:.1f}s has {len(text)} characters; only the first {MAX_COMMAND_CHARS} are read")
            text = text[:MAX_COMMAND_CHARS]
        t = float(t)
        self.commands.append((t, text))
        command = self.read(text, t)
        for note in command.notes:
            self._note(f"command {text!r} at t={t:.1f}s: {note}")
        if command.kind == "none":
            self._note(f"command {text!r} at t={t:.1f}s asks nothing to avoid or lift; say e.g. 'Avoid the rug'")
            return []
        new = []
        for clause in command.clauses:
            if clause.things:
                self.last = clause.things[-1]
            if clause.kind == "lift":
                self._lift(clause, text, t)
            elif clause.kind == "go":
                self._contradiction(clause.things, text, t)
            elif not clause.things:
                self._note(f"command {text!r} at t={t:.1f}s names nothing to avoid; say what to avoid, e.g. 'Avoid the rug'")
            else:
                new += self._avoid(clause, t)
        return new

    def _avoid(self, clause: Command, t: float) -> list[str]:
        until = None if clause.duration_s is None else t + clause.duration_s
        new = []
        for query in clause.things:
            current = self._same(query, t)
            if current is None:
                self.constraints.append(Constraint(query, t, None, clause.distance_m, until))
                new.append(query)
                continue
            # the same thing again: keep the more conservative of the two (larger distance, later end)
            distance = max(current.distance_m, clause.distance_m)
            end = None if until is None or current.until_t is None else max(until, current.until_t)
            if (distance, end) != (current.distance_m, current.until_t):
                self._note(f"{query!r} at t={t:.1f}s: now {distance:g} m extra distance"
                           + (", until lifted" if end is None else f", until t={end:.1f}s"))
            current.distance_m, current.until_t = distance, end
        return new

    def _same(self, query: str, t: float) -> Constraint | None:
        """The constraint in force that ``query`` says again: the same query, or the one constraint whose
        words include all of its words ("toys" while "dog toys" is avoided)."""
        active = self.in_force(t)
        exact = [c for c in active if c.query == query]
        wider = [c for c in active if content_words(query) and content_words(query) <= content_words(c.query)]
        return exact[0] if exact else wider[0] if len(wider) == 1 else None

    def _lift(self, clause: Command, text: str, t: float) -> None:
        """Lift the constraints in force the clause resolved to (:func:`parse_command`); never a guess."""
        active = self.in_force(t)
        named = [c for c in active if c.query in clause.things and c.query not in clause.unresolved]
        if not named:
            self._note(f"command {text!r} at t={t:.1f}s lifts {clause.things or 'nothing named'}, which names no "
                       f"constraint in force ({[c.query for c in active] or 'none'}) for sure; nothing lifted")
            return
        for c in named:
            c.removed_t = t
        self._note(f"lifted {[c.query for c in named]} at t={t:.1f}s")

    def _contradiction(self, things: list[str], text: str, t: float) -> None:
        named = [c.query for c in self.in_force(t) for thing in things if refers_to(thing, c.query)]
        if named:
            self._note(f"command {text!r} at t={t:.1f}s contradicts the constraint on {named}; still avoiding it "
                       f"(to lift it say e.g. 'you can drive over the {named[0]} now')")
        else:
            self._note(f"command {text!r} at t={t:.1f}s names nothing to avoid; ignored")

    def _note(self, message: str) -> None:
        self.messages.append(message)
        log.warning(message)

    @property
    def prompt(self) -> str:
        """The concatenation of all commands (what the paper hands its VLM)."""
        return " ".join(text for _, text in self.commands)
