"""Language commands → detector queries, keeping every command given so far (the paper concatenates them)."""
from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

# Leading phrasings that only say "this is a constraint"; what follows names the thing to avoid.
_PREFIX = re.compile(
    r"^(?:please\s+)?(?:(?:do\s*n[o']?t|never|stop)\s+(?:drive|go|roll|step|walk|move)\s+(?:over|on|onto|into|through|across|near)"
    r"|(?:avoid|skip|dodge|bypass)(?:\s+driving\s+(?:over|on|through|into))?"
    r"|stay\s+(?:away\s+from|off|out\s+of|clear\s+of)|keep\s+(?:away\s+from|off|out\s+of|clear\s+of)"
    r"|(?:do\s*n[o']?t|never)\s+(?:touch|enter|cross|hit)"
    r")\b\s*", re.IGNORECASE)
_ARTICLE = re.compile(r"^(?:the|a|an|any|all|that|this|those|these|my|our)\s+", re.IGNORECASE)
MAX_COMMAND_CHARS = 500      # longer commands are cut (and the cut is reported)
_STOP = {"the", "a", "an", "it", "there", "here", "please", "thanks", "that", "this", "and", "or", "of", "to"}


def _clean(phrase: str) -> str:
    phrase = re.sub(r"[.!?;:]+$", "", phrase.strip())
    while _ARTICLE.match(phrase):
        phrase = _ARTICLE.sub("", phrase, count=1)
    return phrase.strip()


def command_queries(text: str) -> list[str]:
    """Detector queries named by one command (``[]`` when it names nothing usable).

    "Avoid the dog toys and the laundry" → ["dog toys", "laundry"]; "Avoid the floormat and weights" →
    ["floormat and weights"] (one thing, no article after "and"); "Don't drive over the rug" → ["rug"].
    """
    rest = _PREFIX.sub("", text.strip(), count=1)
    pieces = re.split(r"\s*(?:,|\band\b)\s+(?=(?:the|a|an|any|all|my|our)\s)", rest, flags=re.IGNORECASE)
    queries = [_clean(p) for p in pieces]
    return [q for q in queries if any(w.isalpha() and w.lower() not in _STOP for w in re.findall(r"[\w'-]+", q))]


@dataclass
class LanguageConstraints:
    """All commands so far and the queries they name; :meth:`add` returns the new queries."""

    commands: list[tuple[float, str]] = field(default_factory=list)
    queries: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)

    def add(self, text, t: float = 0.0) -> list[str]:
        """Record a command given at time ``t`` [s]. Malformed input is never raised: text that is not a
        string, is empty, names nothing usable or is longer than :data:`MAX_COMMAND_CHARS` is kept in
        :attr:`messages` with what was done about it (and logged)."""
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
        self.commands.append((float(t), text))
        queries = command_queries(text)
        if not queries:
            self._note(f"command {text.strip()!r} at t={t:.1f}s names nothing to avoid; say what to avoid, "
                       f"e.g. 'Avoid the rug'")
        elif not _PREFIX.match(text.strip()):
            self._note(f"command {text.strip()!r} at t={t:.1f}s has no avoid-phrase ('avoid', 'don't drive over', "
                       f"'stay away from', ...); treating {queries} as things to avoid")
        new = [q for q in queries if q not in self.queries]
        self.queries.extend(new)
        return new

    def _note(self, message: str) -> None:
        self.messages.append(message)
        log.warning(message)

    @property
    def prompt(self) -> str:
        """The concatenation of all commands (what the paper hands its VLM)."""
        return " ".join(text for _, text in self.commands)
