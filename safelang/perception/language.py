"""Language commands → constraints that are added, sized, scoped in time and lifted.

One command is parsed (:func:`parse_command`) into what it asks for:

* **avoid** — "Avoid the rug", "Don't drive over the rug", "Stay away from the dog toys and the laundry";
* **avoid at a distance** — "Stay at least 1 m away from the weights", "keep two metres from the laundry",
  "don't get closer than 50 cm to the spill" (digits or number words; m, cm, mm, ft, in): the constraint's
  region is inflated by the distance, on top of the robot radius;
* **for a time** — "... for the next 30 seconds", "for a minute", "for 2 min"; "until I say so" / "until
  further notice" keep it until lifted;
* **lift** — "You may drive over the rug now", "the rug is fine", "forget the rug", "ignore the weights",
  "no need to avoid the spill anymore", "the spill has been cleaned up";
* a bare "drive over the rug" while the rug is avoided contradicts it: the constraint stays (the safe
  reading) and the message says how to lift it.

Nothing unclear is guessed silently: a lift that names nothing in force, a distance that is not a number
("keep a safe distance"), a time that is not a duration ("until lunch") or a contradiction is kept in
:attr:`LanguageConstraints.messages` with what was done about it (and logged).
"""
from __future__ import annotations

import logging
import re
from dataclasses import asdict, dataclass, field

log = logging.getLogger(__name__)

MAX_COMMAND_CHARS = 500      # longer commands are cut (and the cut is reported)
_STOP = {"the", "a", "an", "it", "there", "here", "please", "thanks", "that", "this", "and", "or", "of", "to",
         "now", "anymore", "any", "more", "again", "all", "my", "our", "your", "area", "thing", "things", "stuff",
         "on", "in", "at", "from", "by", "with", "over", "near", "off", "up", "out", "away"}

# --- numbers and units --------------------------------------------------------------------------------------
_WORDS = {"zero": 0, "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8,
          "nine": 9, "ten": 10, "eleven": 11, "twelve": 12, "fifteen": 15, "twenty": 20, "thirty": 30,
          "forty": 40, "fifty": 50, "sixty": 60, "ninety": 90, "hundred": 100, "a": 1, "an": 1,
          "half a": 0.5, "half an": 0.5, "a half": 0.5, "one and a half": 1.5, "a couple of": 2, "a couple": 2,
          "couple of": 2}
_NUMBER = (r"\d+(?:[.,]\d+)?|one\s+and\s+a\s+half|half\s+an?|a\s+half|a\s+couple(?:\s+of)?|couple\s+of|"
           + "|".join(sorted((w for w in _WORDS if " " not in w), key=len, reverse=True)))
_LENGTH_UNITS = {"mm": 0.001, "millimeter": 0.001, "millimetre": 0.001, "cm": 0.01, "centimeter": 0.01,
                 "centimetre": 0.01, "m": 1.0, "meter": 1.0, "metre": 1.0, "ft": 0.3048, "foot": 0.3048,
                 "feet": 0.3048, "in": 0.0254, "inch": 0.0254, "inches": 0.0254}
_LENGTH = r"(?P<num>" + _NUMBER + r")\s*-?\s*(?P<unit>millimet(?:er|re)s?|mm|centimet(?:er|re)s?|cm|met(?:er|re)s?|m|ft|foot|feet|inch(?:es)?|in)\b"
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "min": 60.0, "minute": 60.0, "h": 3600.0, "hr": 3600.0,
               "hour": 3600.0}


def _number(word: str) -> float:
    word = " ".join(word.lower().split())
    if word in _WORDS:
        return float(_WORDS[word])
    return float(word.replace(",", "."))


def _unit(word: str, table: dict[str, float]) -> float:
    word = word.lower()
    for candidate in (word, word.rstrip("s"), word[:-2] if word.endswith("es") else word):
        if candidate in table:
            return table[candidate]
    raise KeyError(word)


# --- the phrasings ------------------------------------------------------------------------------------------
_F = re.IGNORECASE
_MOVE = r"(?:drive|go|roll|step|walk|move|pass|travel|cross|ride)"
_ONTO = r"(?:over|on|onto|into|through|across|near|past|by|around)"
_AVOID = re.compile(
    r"^(?:please\s+)?(?:(?:do\s*n[o']?t|never|stop|no)\s+" + _MOVE + r"(?:ing)?\s+" + _ONTO +
    r"|(?:avoid|skip|dodge|bypass|steer\s+clear\s+of|keep\s+clear\s+of|stay\s+clear\s+of)(?:\s+(?:driving|going)\s+" + _ONTO + r")?"
    r"|(?:stay|keep|remain)\s+(?:away\s+from|off|out\s+of|clear\s+of|off\s+of)"
    r"|(?:do\s*n[o']?t|never)\s+(?:touch|enter|cross|hit|go\s+near|get\s+near|come\s+near)"
    r")\b\s*", _F)
_DISTANCE = [re.compile(p, _F) for p in (
    r"^(?:please\s+)?(?:stay|keep|remain|be|maintain)\s+(?:at\s+least\s+|a\s+(?:minimum\s+)?distance\s+of\s+|(?:a\s+)?minimum\s+of\s+|no\s+less\s+than\s+)?"
    + _LENGTH + r"\s+(?:away\s+|clear\s+)?(?:from|of)\s+",
    r"^(?:please\s+)?keep\s+(?:at\s+least\s+)?" + _LENGTH + r"\s+(?:between\s+(?:you|yourself)\s+and|from|to)\s+",
    r"^(?:please\s+)?(?:do\s*n[o']?t|never)\s+(?:get|come|go|drive|move)\s+(?:any\s+)?(?:closer\s+than\s+|within\s+|nearer\s+than\s+)"
    + _LENGTH + r"\s+(?:to|of|from)\s+",
    r"^(?:please\s+)?(?:stay|keep)\s+(?:out\s+of\s+|outside\s+)?(?:a\s+)?" + _LENGTH + r"\s+(?:radius|circle|zone)\s+(?:around|of)\s+",
    r"^(?:please\s+)?(?:keep|maintain|leave)\s+(?:at\s+least\s+)?(?:a\s+)?" + _LENGTH + r"\s+(?:distance|gap|clearance|buffer|margin)\s+"
    r"(?:from|to|around)\s+",
)]
# a distance after the thing: "stay away from the weights by at least 1 m", "avoid the rug, 2 metres at least"
_TRAILING_DISTANCE = re.compile(r"\s*,?\s*(?:by\s+|with\s+|keeping\s+)?(?:at\s+least\s+|a\s+(?:margin|distance)\s+of\s+)?" + _LENGTH
                                + r"(?:\s+(?:away|clearance|margin|distance|at\s+least))?\s*$", _F)
_VAGUE_DISTANCE = re.compile(
    r"^(?:please\s+)?(?:stay|keep|remain)\s+(?:well\s+away|far\s+away|far|well\s+clear|(?:a\s+)?(?:safe|good|some|your)\s+distance)\s+"
    r"(?:away\s+)?(?:from|of)\s+", _F)
_LIFT = [re.compile(p, _F) for p in (
    r"^(?:.*?\b)?(?:you\s+)?(?:may|can|could|(?:are|'re)\s+(?:now\s+)?(?:allowed|free|permitted)\s+to)\s+(?:now\s+)?(?:also\s+)?"
    + _MOVE + r"\s+" + _ONTO + r"\s+",
    r"^(?:.*?\b)?(?:it'?s|it\s+is)\s+(?:now\s+)?(?:ok|okay|fine|safe|alright|all\s+right)\s+to\s+" + _MOVE + r"\s+" + _ONTO + r"\s+",
    r"^(?:please\s+)?(?:forget|ignore|disregard|drop|cancel|never\s*mind|remove|lift)\s+(?:about\s+|the\s+constraint\s+(?:on|about)\s+)?",
    r"^(?:.*?\b)?(?:you\s+)?(?:no\s+longer\s+(?:need\s+to\s+|have\s+to\s+)?|(?:do\s*n[o']?t|no)\s+(?:need|have)\s+to\s+|no\s+need\s+to\s+"
    r"|(?:do\s*n[o']?t|never)\s+(?:bother\s+(?:to\s+)?)?|(?:can|may)\s+stop\s+|stop\s+)avoid(?:ing)?\s+",
)]
_LIFT_STATE = re.compile(
    r"^(?P<target>.+?)\s+(?:is|are|'s|'re|has\s+been|have\s+been)\s+(?:now\s+)?(?:fine|ok|okay|safe|alright|all\s+right|allowed|"
    r"not\s+a\s+problem|no\s+problem|no\s+longer\s+(?:a\s+problem|off[-\s]limits|forbidden|dangerous)|not\s+off[-\s]limits|"
    r"(?:cleaned|cleaned\s+up|gone|removed|put\s+away|tidied(?:\s+up)?|picked\s+up|dry))"
    r"(?:\s+to\s+" + _MOVE + r"(?:\s+" + _ONTO + r")?)?(?:\s+(?:now|again))?$", _F)
_GO = re.compile(r"^(?:please\s+)?(?:just\s+)?" + _MOVE + r"\s+" + _ONTO + r"\s+", _F)
_FOR = re.compile(r"\s*\bfor\s+(?:the\s+)?(?:next\s+|another\s+|about\s+|around\s+)?(?P<num>" + _NUMBER +
                  r")?\s*(?P<unit>seconds?|secs?|s|minutes?|mins?|hours?|hrs?|h)\b", _F)
_UNTIL_LIFTED = re.compile(r"\s*\b(?:until|till|til)\s+(?:i\s+(?:say\s+(?:so|otherwise)|tell\s+you(?:\s+otherwise)?)|"
                           r"further\s+notice|(?:you\s+are|you're)\s+told\s+otherwise|told\s+otherwise)\b", _F)
_UNTIL_OTHER = re.compile(r"\s*\b(?:until|till|for\s+(?:a\s+)?(?:while|bit|moment|little))\b.*$", _F)
_ARTICLE = re.compile(r"^(?:the|a|an|any|all|that|this|those|these|my|our|your)\s+", _F)
_TAIL = re.compile(r"(?:\s*,\s*|\s+)(?:now|anymore|any\s+more|again|as\s+well|too|please|though|then|for\s+now|thanks|"
                   r"thank\s+you|ok|okay)$", _F)
_EVERYTHING = re.compile(r"^(?:everything|all(?:\s+(?:of\s+)?(?:it|them|that|the\s+constraints))?|all\s+constraints|"
                         r"every\s+constraint|the\s+constraints)$", _F)


def _clean(phrase: str) -> str:
    phrase = re.sub(r"[.!?;:,]+$", "", phrase.strip())
    changed = True
    while changed:
        before = phrase
        phrase = _TAIL.sub("", phrase)
        phrase = re.sub(r"[.!?;:,]+$", "", phrase.strip())
        while _ARTICLE.match(phrase):
            phrase = _ARTICLE.sub("", phrase, count=1)
        changed = phrase != before
    return phrase.strip()


def _things(rest: str) -> list[str]:
    """The things a command names: "the dog toys and the laundry" → ["dog toys", "laundry"]; "the floormat
    and weights" → ["floormat and weights"] (one thing, no article after "and")."""
    pieces = re.split(r"\s*(?:,|\band\b)\s+(?=(?:the|a|an|any|all|my|our)\s)", rest, flags=re.IGNORECASE)
    queries = [_clean(p) for p in pieces]
    return [q for q in queries if content_words(q)]


def content_words(phrase: str) -> set[str]:
    """The words that name something, lower-case and singular ("the free weights area" → {free, weight})."""
    words = set()
    for w in re.findall(r"[a-z0-9']+", phrase.lower()):
        if w in _STOP or not any(ch.isalpha() for ch in w):
            continue
        for suffix, repl in (("ies", "y"), ("ses", "s"), ("s", "")):
            if w.endswith(suffix) and len(w) > len(suffix) + 2 and not w.endswith("ss"):
                w = w[: -len(suffix)] + repl
                break
        words.add(w)
    return words


def refers_to(phrase: str, name: str) -> bool:
    """Whether ``phrase`` ("the weights") names the same thing as ``name`` ("free weights area"): they
    share a content word (:func:`content_words`)."""
    return bool(content_words(phrase) & content_words(name))


@dataclass
class Command:
    """One parsed command: ``kind`` ``'avoid'`` | ``'lift'`` | ``'go'`` (a bare "drive over X") |
    ``'none'``; the ``things`` it names; ``distance_m`` to keep (avoid); ``duration_s`` (``None``: until
    lifted); ``notes`` on what was unclear and how it was read; ``explicit``: it has an avoid-phrase."""

    kind: str
    things: list[str]
    distance_m: float = 0.0
    duration_s: float | None = None
    notes: list[str] = field(default_factory=list)
    explicit: bool = True


def parse_command(text: str) -> Command:
    """Read one command (module docstring)."""
    text = " ".join(text.split())
    notes: list[str] = []
    duration = None
    scoped = _FOR.search(text)
    if scoped:
        num = scoped.group("num")
        duration = (_number(num) if num else 1.0) * _unit(scoped.group("unit"), _TIME_UNITS)
        text = (text[:scoped.start()] + text[scoped.end():]).strip()
    forever = _UNTIL_LIFTED.search(text)
    if forever:
        text = (text[:forever.start()] + text[forever.end():]).strip()
    other = _UNTIL_OTHER.search(text)
    if other:
        notes.append(f"{other.group(0).strip()!r} is not a duration; the constraint holds until lifted")
        text = text[:other.start()].strip()
    body = re.sub(r"[.!?;:,]+$", "", text.strip())
    for pattern in _LIFT:
        m = pattern.match(body)
        if m:
            return Command("lift", [_clean(body[m.end():])], notes=notes)
    m = _LIFT_STATE.match(body)
    if m and not _AVOID.match(body):
        return Command("lift", [_clean(m.group("target"))], notes=notes)
    for pattern in _DISTANCE:
        m = pattern.match(body)
        if m:
            distance = _number(m.group("num")) * _unit(m.group("unit"), _LENGTH_UNITS)
            return Command("avoid", _things(body[m.end():]), distance, duration, notes)
    m = _VAGUE_DISTANCE.match(body)
    if m:
        notes.append("the distance is not a number; avoiding without extra distance (say e.g. 'stay 1 m away from ...')")
        return Command("avoid", _things(body[m.end():]), 0.0, duration, notes)
    m = _AVOID.match(body)
    if m:
        rest, distance = body[m.end():], 0.0
        trailing = _TRAILING_DISTANCE.search(rest)
        if trailing:
            distance = _number(trailing.group("num")) * _unit(trailing.group("unit"), _LENGTH_UNITS)
            rest = rest[:trailing.start()]
        return Command("avoid", _things(rest), distance, duration, notes)
    m = _GO.match(body)
    if m:
        return Command("go", _things(body[m.end():]), notes=notes)
    return Command("avoid", _things(body), 0.0, duration, notes, explicit=False)


def command_queries(text: str) -> list[str]:
    """Detector queries an avoid-command names (``[]`` for anything else)."""
    c = parse_command(text)
    return c.things if c.kind == "avoid" else []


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
        t = float(t)
        self.commands.append((t, text))
        command = parse_command(text)
        for note in command.notes:
            self._note(f"command {text!r} at t={t:.1f}s: {note}")
        if command.kind == "lift":
            self._lift(command.things, text, t)
            return []
        if command.kind == "go":
            self._contradiction(command.things, text, t)
            return []
        if not command.things:
            self._note(f"command {text!r} at t={t:.1f}s names nothing to avoid; say what to avoid, e.g. 'Avoid the rug'")
            return []
        if not command.explicit:
            self._note(f"command {text!r} at t={t:.1f}s has no avoid-phrase ('avoid', 'don't drive over', "
                       f"'stay away from', ...); treating {command.things} as things to avoid")
        until = None if command.duration_s is None else t + command.duration_s
        new = []
        for query in command.things:
            current = next((c for c in self.in_force(t) if c.query == query), None)
            if current is None:
                self.constraints.append(Constraint(query, t, None, command.distance_m, until))
                new.append(query)
                continue
            # the same thing again: keep the more conservative of the two (larger distance, later end)
            distance = max(current.distance_m, command.distance_m)
            end = None if until is None or current.until_t is None else max(until, current.until_t)
            if (distance, end) != (current.distance_m, current.until_t):
                self._note(f"{query!r} at t={t:.1f}s: now {distance:g} m extra distance"
                           + (", until lifted" if end is None else f", until t={end:.1f}s"))
            current.distance_m, current.until_t = distance, end
        return new

    def _lift(self, targets: list[str], text: str, t: float) -> None:
        active = self.in_force(t)
        target = targets[0] if targets else ""
        named = active if _EVERYTHING.match(target) else [c for c in active if refers_to(target, c.query)]
        if not named:
            self._note(f"command {text!r} at t={t:.1f}s lifts {target!r}, which names no constraint in force "
                       f"({[c.query for c in active] or 'none'}); nothing lifted")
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
