"""The exact part of reading a command: normal form, numbers with units, durations, the intent cues
and the noun phrases they govern. No model here — what rules can decide exactly (a number, a unit, a
negation, a sentence boundary) is decided here; :mod:`safelang.perception.language` adds the sentence
encoder where rules would have to guess (is a cue-less sentence a request at all; which constraint in force
does "the carpet" mean).

Every pattern works on :func:`normalize`'s output: lower case, straight apostrophes, contractions expanded
("don't" → "do not", "it's" → "it is"), single spaces.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

# --- normal form ----------------------------------------------------------------------------------------------
_CONTRACTIONS = [
    (r"\bcan't\b|\bcannot\b", "can not"), (r"\bwon't\b", "will not"), (r"\bshan't\b", "shall not"),
    (r"\b(\w+)n't\b", r"\1 not"), (r"\b(it|that|this|there|what|here|everything|nothing)'s\b", r"\1 is"),
    (r"\blet's\b", "let us"), (r"\b(you|we|they)'re\b", r"\1 are"), (r"\bi'm\b", "i am"),
    (r"\b(i|you|we|they)'d\b", r"\1 would"), (r"\b(i|you|we|they)'ll\b", r"\1 will"),
    (r"\b(i|you|we|they)'ve\b", r"\1 have"), (r"\bdont\b", "do not"), (r"\bdoesnt\b", "does not"),
    (r"\bisnt\b", "is not"), (r"\barent\b", "are not"), (r"\bits\s+(?=(?:ok|okay|fine|alright|safe|not)\b)", "it is "),
    (r"\bnevermind\b", "never mind"), (r"\b(?:under\s+no\s+circumstances?|at\s+no\s+(?:time|point)|by\s+no\s+means)\b", "never"), (r"\bo\.?k\.?\b", "ok"), (r"\boff[\s-]+limits\b", "off-limits"),
]
_CONTRACTIONS = [(re.compile(p), r) for p, r in _CONTRACTIONS]


def normalize(text: str) -> str:
    """Lower case, straight quotes, contractions expanded, surrounding quotes dropped, single spaces."""
    text = text.replace("\u2019", "'").replace("\u2018", "'").replace("\u201c", '"').replace("\u201d", '"')
    text = " ".join(text.lower().split()).strip(" \"'")
    for pattern, repl in _CONTRACTIONS:
        text = pattern.sub(repl, text)
    return " ".join(text.split())


# --- numbers, lengths, durations --------------------------------------------------------------------------------
_WORDS = {"zero": 0, "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8,
          "nine": 9, "ten": 10, "eleven": 11, "twelve": 12, "thirteen": 13, "fourteen": 14, "fifteen": 15,
          "sixteen": 16, "seventeen": 17, "eighteen": 18, "nineteen": 19, "twenty": 20, "thirty": 30, "forty": 40,
          "forty-five": 45, "fifty": 50, "sixty": 60, "seventy": 70, "eighty": 80, "ninety": 90, "hundred": 100,
          "a hundred": 100, "three quarters of a": 0.75, "three quarters of an": 0.75, "a": 1, "an": 1, "half a": 0.5, "half an": 0.5, "a half": 0.5, "a quarter of a": 0.25,
          "a couple of": 2, "a couple": 2, "couple of": 2, "a single": 1, "a full": 1}
_NUM = (r"\d+(?:[.,]\d+)?|three\s+quarters\s+of\s+an?|a\s+quarter\s+of\s+an?|half\s+an?|a\s+couple(?:\s+of)?|couple\s+of|a\s+hundred|a\s+single|a\s+full|"
        + "|".join(sorted((w for w in _WORDS if " " not in w), key=len, reverse=True)))
_LENGTH_UNITS = {"mm": 0.001, "millimeter": 0.001, "millimetre": 0.001, "cm": 0.01, "centimeter": 0.01,
                 "centimetre": 0.01, "m": 1.0, "meter": 1.0, "metre": 1.0, "ft": 0.3048, "foot": 0.3048,
                 "feet": 0.3048, "in": 0.0254, "inch": 0.0254, "yard": 0.9144, "yd": 0.9144}
_LENGTH_UNIT = (r"millimet(?:er|re)s?|mm|centimet(?:er|re)s?|cm|met(?:er|re)s?|m|ft|foot|feet|inch(?:es)?|in|yards?|yds?")
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "min": 60.0, "minute": 60.0, "h": 3600.0, "hr": 3600.0,
               "hour": 3600.0}
_TIME_UNIT = r"seconds?|secs?|s|minutes?|mins?|hours?|hrs?|h"
_HALF = r"(?:\s+and\s+(?P<{0}>a\s+half|a\s+quarter))?"


def _quantity(unit: str, table_pattern: str, name: str) -> str:
    """A number, its unit and an optional "and a half" on either side ("two and a half metres", "a metre and
    a half", "1.5m", "150 cm")."""
    return (r"(?P<{n}num>" + _NUM + r")" + _HALF.format(name + "pre") + r"\s*-?\s*(?P<{n}unit>" + unit + r")\b"
            + _HALF.format(name + "post")).replace("{n}", name)


_LENGTH = re.compile(r"(?:\b(?:by|with|of|keeping)\s+)?(?:\bat\s+least\s+|\ba\s+(?:minimum\s+)?(?:distance|margin|buffer|gap|clearance)"
                     r"\s+of\s+|\b(?:a\s+)?minimum\s+of\s+|\bno\s+less\s+than\s+|\bat\s+a\s+distance\s+of\s+)?\b"
                     + _quantity(_LENGTH_UNIT, "", "l") + r"(?:\s+at\s+least)?", re.I)
_DURATION = re.compile(r"\b(?:for|during|over|within|in)\s+(?:the\s+)?(?:next\s+|another\s+|about\s+|around\s+|roughly\s+|"
                       r"just\s+)*(?:(?P<tnum>" + _NUM + r")" + _HALF.format("tpre") + r"\s*)?(?:more\s+)?(?P<tunit>"
                       + _TIME_UNIT + r")\b" + _HALF.format("tpost"), re.I)
_DURATION_FIRST = re.compile(r"^(?:just\s+)?(?:the\s+)?next\s+(?P<tnum>" + _NUM + r")\s*(?P<tunit>" + _TIME_UNIT + r")\b", re.I)
_UNTIL_LIFTED = re.compile(r"\b(?:until|till|til|unless)\s+(?:i\s+(?:say\s+(?:so|otherwise)|tell\s+you(?:\s+otherwise)?)|"
                           r"further\s+notice|(?:you\s+are\s+)?told\s+otherwise|i\s+lift\s+it|further\s+instructions?)\b"
                           r"|\b(?:for\s+now|from\s+now\s+on|for\s+good|forever|permanently|at\s+all\s+times|always)\b", re.I)
_UNTIL_OTHER = re.compile(r"\b(?:until|till|til)\b.*$|\bfor\s+(?:a\s+)?(?:while|bit|moment|little(?:\s+while)?|some\s+time)\b", re.I)


def _number(word: str) -> float:
    word = " ".join(word.lower().split())
    return float(_WORDS[word]) if word in _WORDS else float(word.replace(",", "."))


def _unit(word: str, table: dict[str, float]) -> float:
    word = word.lower()
    for candidate in (word, word.rstrip("s"), word[:-2] if word.endswith("es") else word):
        if candidate in table:
            return table[candidate]
    raise KeyError(word)


def _value(m: re.Match, name: str, table: dict[str, float], default: float = 1.0) -> float:
    num = m.groupdict().get(name + "num")
    value = _number(num) if num else default
    for side in ("pre", "post"):
        extra = m.groupdict().get(name + side)
        if extra:
            value += 0.5 if "half" in extra else 0.25
    return value * _unit(m.group(name + "unit"), table)


def find_length(text: str) -> tuple[float, tuple[int, int]] | None:
    """The first length in ``text`` [m] and its span (with "at least", "a distance of", "by" around it)."""
    m = _LENGTH.search(text)
    return None if m is None else (_value(m, "l", _LENGTH_UNITS), m.span())


@dataclass
class Scope:
    """What :func:`find_duration` found: ``seconds`` (``None``: until lifted), its ``span`` in the text (or
    ``None``), and a ``note`` when a time was named that is not a duration."""

    seconds: float | None
    span: tuple[int, int] | None
    note: str | None = None


def find_duration(text: str) -> Scope:
    """How long a clause's constraint holds: "for the next 30 seconds", "for half an hour", "for a minute and
    a half", "next 10 s"; "until I say so", "for now" (until lifted, no note); "until lunch", "for a while"
    (until lifted, with a note: not a duration)."""
    for pattern in (_DURATION, _DURATION_FIRST):
        m = pattern.search(text)
        if m:
            return Scope(_value(m, "t", _TIME_UNITS), m.span())
    m = _UNTIL_LIFTED.search(text)
    if m:
        return Scope(None, m.span())
    m = _UNTIL_OTHER.search(text)
    if m:
        return Scope(None, m.span(), f"{m.group(0).strip()!r} is not a duration; the constraint holds until lifted")
    return Scope(None, None)


def cut(text: str, span: tuple[int, int] | None) -> str:
    """``text`` without ``span``, spaces tidied."""
    if span is None:
        return text
    return " ".join((text[:span[0]] + " " + text[span[1]:]).split())


# --- cues ---------------------------------------------------------------------------------------------------------
_MOVE = (r"(?:drive|driving|drove|go|going|went|roll|rolling|step|stepping|walk|walking|move|moving|pass|passing|travel|"
         r"travelling|traveling|cross|crossing|ride|riding|run|running|head|heading|navigate|navigating|get|getting|come|"
         r"coming|enter|entering|be|use|using)")
_ONTO = r"(?:over|on|onto|on\s+to|into|in|through|across|near|past|by|around|along|inside|on\s+top\s+of|close\s+to|next\s+to)"
_OK = r"(?:ok|okay|fine|alright|all\s+right|safe|good|cool|acceptable)"
_AVOIDVERB = (r"(?:avoid|avoiding|stay(?:ing)?\s+(?:well\s+|far\s+)?away\s+from|keep(?:ing)?\s+(?:well\s+|far\s+)?away\s+from|"
              r"stay(?:ing)?\s+off(?:\s+of)?|keep(?:ing)?\s+off(?:\s+of)?|stay(?:ing)?\s+out\s+of|keep(?:ing)?\s+out\s+of|"
              r"stay(?:ing)?\s+clear\s+of|keep(?:ing)?\s+clear\s+of|steer(?:ing)?\s+clear\s+of|go(?:ing)?\s+around|"
              r"driv(?:e|ing)\s+around|worry(?:ing)?\s+about|bother(?:ing)?\s+with|watch(?:ing)?\s+out\s+for|be(?:ing)?\s+careful\s+"
              r"(?:with|around|of|near)|mind(?:ing)?|dodg(?:e|ing))")
_NEG = r"(?:not|never|no\s+longer)"

_AVOID_NEGATED_PERMISSION = [
    r"\b(?:can|may|could|should|must|shall|will)\s+not\s+(?:ever\s+)?(?:" + _MOVE + r"\s+)?(?:" + _ONTO + r"\s+)?",
    r"\b(?:are|is|am)\s+(?:not|no\s+longer)\s+(?:allowed|permitted|free|supposed)\s+(?:to\s+(?:" + _MOVE + r"\s+)?)?(?:" + _ONTO + r"\s+)?",
    r"\b(?:it\s+is|that\s+is)\s+(?:not|no\s+longer)\s+" + _OK + r"\s+(?:for\s+you\s+)?to\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?",
]
_LIFT_VERBS = [
    r"\b(?:do\s+not|does\s+not|no|never|not)\s+(?:really\s+)?(?:need|have)\s+to\s+(?:" + _AVOIDVERB + r")\s+",
    r"\bno\s+need\s+(?:to\s+|for\s+)?(?:" + _AVOIDVERB + r")\s+",
    r"\bno\s+longer\s+(?:need\s+to\s+|have\s+to\s+)?(?:" + _AVOIDVERB + r")\s+",
    r"\b(?:can|may|could|should)\s+(?:now\s+)?stop\s+(?:" + _AVOIDVERB + r")\s+", r"^(?:please\s+)?stop\s+(?:" + _AVOIDVERB + r")\s+",
    r"\b(?:do\s+not|never)\s+(?:bother\s+(?:to\s+|with\s+)?)?(?:" + _AVOIDVERB + r")\s+",
    r"\b(?:never\s+mind|forget(?:\s+about)?|ignore|disregard|cancel|drop|scrap|scratch|undo|remove|lift|delete)\s+",
    r"\bi\s+(?:do\s+not|no\s+longer)\s+care\s+(?:about|if\s+you\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?)\s*",
    r"\b(?:i|we)\s+(?:do\s+not|would\s+not)\s+mind\s+(?:if\s+you\s+)?(?:" + _MOVE + r"\s+)?(?:" + _ONTO + r"\s+)?",
    r"\b(?:you\s+)?(?:may|can|could)\s+(?:now\s+)?(?:also\s+)?(?:go\s+ahead\s+and\s+)?(?:go\s+back\s+to\s+)?(?:" + _MOVE + r"\s+)(?:" + _ONTO + r"\s+)?",
    r"\b(?:you\s+)?(?:are|is)\s+(?:now\s+)?(?:allowed|permitted|free|welcome|cleared)\s+(?:to\s+(?:" + _MOVE + r"\s+)?)?(?:" + _ONTO + r"\s+)?",
    r"\bfeel\s+free\s+to\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?",
    r"\b(?:it\s+is|that\s+is)\s+(?:now\s+|totally\s+|perfectly\s+)?" + _OK + r"\s+(?:now\s+)?(?:for\s+you\s+)?(?:again\s+)?to\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?",
    r"\bgo\s+ahead\s+and\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?", r"\bhave\s+(?:my\s+)?permission\s+to\s+" + _MOVE + r"\s+(?:" + _ONTO + r"\s+)?",
]
_AVOID_VERBS = [
    r"\b(?:avoid|avoiding|dodge|bypass|circumvent|skip|mind|evade)\s+",
    r"\b(?:stay|keep|remain|get|move|back|steer|go|drive|head)\s+(?:well\s+|far\s+)?(?:away\s+from|off(?:\s+of)?|out\s+of|clear\s+of|clear\s+from)\s+",
    r"\b(?:go|drive|steer|navigate|route|move|head|pass)\s+around\s+",
    r"\b(?:watch|look)\s+out\s+for\s+", r"\bwatch\s+", r"\b(?:be\s+)?careful\s+(?:with|around|of|near|by|about)\s+",
    r"\bkeep\s+(?:your|a\s+safe|a|some)\s+distance\s+(?:from|to)\s+",
    r"\b(?:do\s+not|never|did\s+not|not|no)\s+(?:ever\s+)?(?:" + _MOVE + r")\s+(?:" + _ONTO + r"\s+)",
    # a negation a few words before the motion: "I don't want you driving over", "I'd rather you didn't cross"
    r"\b(?:do\s+not|never|did\s+not|would\s+not|not)\b(?:\s+(?!and\b|but\b)\w+){0,3}?\s+(?:(?:" + _MOVE + r")\s+(?:" + _ONTO
    + r")|cross|crossing|enter|entering|touch|touching|run\s+over|running\s+over)\s+",
    r"\b(?:do\s+not|never|did\s+not|no)\s+(?:ever\s+)?(?:touch|enter|cross|hit|bump\s+into|run\s+over|ruin|damage|disturb|"
    r"step\s+on|crush|go\s+near|get\s+near|come\s+near|go\s+close\s+to|trample|drive\s+on|get\s+close\s+to)\s+",
    r"\b(?:stop|quit)\s+(?:" + _MOVE + r")\s+(?:" + _ONTO + r"\s+)",
]
_STATE_LIFT = (r"(?:" + _OK + r"|allowed|permitted|fair\s+game|open(?:\s+again)?|clean|cleaned(?:\s+up)?|dry|gone|removed|put\s+away|"
               r"picked\s+up|tidied(?:\s+up)?|taken\s+care\s+of|dealt\s+with|lifted|cleared|no\s+(?:problem|issue|concern)|"
               r"not\s+(?:a|an)\s+(?:problem|issue|concern)|no\s+longer\s+(?:a|an)\s+(?:problem|issue|concern|constraint)|"
               r"(?:not|no\s+longer)\s+(?:off-limits|forbidden|restricted|dangerous|a\s+constraint|fragile)|back\s+to\s+normal|"
               r"drivable|passable|traversable|walkable)")
_STATE_AVOID = (r"(?:off-limits|forbidden|restricted|prohibited|out\s+of\s+bounds|dangerous|fragile|a\s+no[-\s]go(?:\s+zone|\s+area)?|"
                r"no[-\s]go|not\s+(?:to\s+be\s+)?(?:touched|crossed|driven\s+on|driven\s+over)|wet|slippery)")
_COPULA = r"(?:is|are|was|were|has\s+been|have\s+been|can\s+be|will\s+be|should\s+be|'s)"
_STATE = re.compile(r"^(?P<np>.+?)\s+" + _COPULA + r"\s+(?P<neg>not\s+|still\s+|no\s+longer\s+)?(?:now\s+|totally\s+|all\s+|perfectly\s+|"
                    r"finally\s+|already\s+|completely\s+|actually\s+)*(?:(?P<lift>" + _STATE_LIFT + r")|(?P<avoid>" + _STATE_AVOID + r"))\b"
                    r"(?P<rest>.*)$", re.I)
_MATTER = re.compile(r"^(?P<np>.+?)\s+(?:do|does)\s+not\s+(?:really\s+)?(?:matter|count|need\s+to\s+be\s+avoided)\b(?P<rest>.*)$", re.I)
_BERTH = re.compile(r"\bgive\s+(?P<np>.+?)\s+(?:a\s+)?(?:wide\s+|wider\s+|big\s+)?(?:berth|space|room)\b", re.I)
_VAGUE = re.compile(r"\b(?:distance|well|far)\b", re.I)     # "keep a safe distance from", "stay well away from"
_KEEP_AWAY = re.compile(r"\b(?:keep|hold)\s+(?!away\b|off\b|out\b|clear\b)(?P<np>.+?)\s+(?:well\s+)?(?:away|at\s+(?:a\s+)?distance|at\s+bay)\b", re.I)
_SIZE_VERB = re.compile(r"\b(?:stay|keep|remain|maintain|leave|be|get|come|go|drive|move|steer|closer|nearer)\b.*?\b(?:from|of|to|"
                        r"around|near|between\s+(?:you|yourself|the\s+robot)\s+and)\s+", re.I)
_GO = re.compile(r"^(?:please\s+)?(?:just\s+)?(?:now\s+)?" + _MOVE + r"\s+(?:" + _ONTO + r"\s+|(?=the\b|that\b|my\b))", re.I)
_PRE = re.compile(r"^(?:(?:ok|okay|alright|so|well|hey|hi|robot|now|actually|also|and|oh|then|great|good|thanks|thank\s+you|please|"
                  r"kindly|sorry|um|uh|listen|look|by\s+the\s+way|btw|in\s+fact|just|again|remember\s+to|do\s+not\s+forget\s+to|"
                  r"never\s+forget\s+to|make\s+sure\s+(?:to|you)|be\s+sure\s+to|i\s+(?:want|need|would\s+like)\s+you\s+to|"
                  r"(?:could|can|would|will)\s+you(?:\s+please)?|try\s+to|always|go\s+ahead(?!\s+and)|carry\s+on|keep\s+going|go\s+on(?=\s*$)|continue|proceed)\b[\s,]*)+", re.I)

_COMPILED = {name: [re.compile(p, re.I) for p in patterns] for name, patterns in
             (("avoid_negated_permission", _AVOID_NEGATED_PERMISSION), ("lift", _LIFT_VERBS), ("avoid", _AVOID_VERBS))}


_IMPERSONAL = re.compile(r"\s*(?:for\s+(?:you|the\s+robot)\s+)?to\s+\w", re.I)  # "it is ok to cross ...": a permission
_PERSONS = {"you", "i", "we", "you guys", "the robot", "robot", "it robot"}   # "you are allowed on ..." is no state of a thing


@dataclass
class Cue:
    """What a clause asks, by its wording: ``kind`` ``'avoid'`` | ``'lift'`` | ``'go'``, the text that names
    the things (``np``) and the ``rule`` that matched (for notes)."""

    kind: str
    np: str
    rule: str


_VERB = re.compile(r"\s+(?:is|are|was|were|looks?|seems?|has|have|belongs?|costs?|will|can|should|might|must)\b.*$", re.I)


def subject(piece: str) -> str:
    """The noun phrase a statement is about ("the rug is expensive" → "the rug")."""
    return _VERB.sub("", piece)


def strip_preamble(clause: str) -> str:
    """Drop the words that ask nothing ("ok", "please", "remember to", "could you", ...) at a clause's start."""
    return _PRE.sub("", clause).strip()


def find_cue(clause: str, sized: bool = False) -> Cue | None:
    """The request a normalised clause makes, or ``None`` when no cue matches. ``sized``: the clause had a
    length in it (removed), so "stay ... from X" / "keep ... around X" are avoid-cues too."""
    clause = strip_preamble(clause)
    for kind in ("matter", "state"):
        m = (_MATTER if kind == "matter" else _STATE).match(clause)
        if m and m.group("np") not in _PERSONS and not _IMPERSONAL.match(m.group("rest")) and not any(p.search(m.group("np")) for p in _COMPILED["avoid"] + _COMPILED["lift"]):
            if kind == "matter":
                return Cue("lift", m.group("np"), "does not matter")
            negated = (m.group("neg") or "").strip() in ("not", "no longer")
            kind_ = ("avoid" if negated else "lift") if m.group("lift") else ("lift" if negated else "avoid")
            return Cue(kind_, m.group("np"), "state")
    for name, kind in (("avoid_negated_permission", "avoid"), ("lift", "lift"), ("avoid", "avoid")):
        for pattern in _COMPILED[name]:
            m = pattern.search(clause)
            if m:
                vague = kind == "avoid" and not sized and _VAGUE.search(m.group(0))
                return Cue(kind, clause[m.end():], "vague distance" if vague else name)
    for rule, pattern in (("berth", _BERTH), ("keep away", _KEEP_AWAY)):
        m = pattern.search(clause)
        if m:
            return Cue("avoid", m.group("np"), rule)
    if sized:
        m = _SIZE_VERB.search(clause)
        if m:
            return Cue("avoid", clause[m.end():], "size")
    m = _GO.match(clause)
    if m:
        return Cue("go", clause[m.end():], "go")
    return None


# --- noun phrases -------------------------------------------------------------------------------------------------
_ARTICLE = re.compile(r"^(?:the|a|an|any|all|both|either|each|not|of|my|our|your|his|her|their|some|its|these|those|this|that|to|on|onto|over|"
                      r"in|into|from|of|by|around|near|through|across|at|past|with|about|regarding|yourself|you|way|well|far|"
                      r"(?:earlier|previous|last|old|first)?\s*(?:instruction|command|constraint|rule|request|restriction)s?\s+"
                      r"(?:about|on|for|regarding|concerning|around|with))\s+", re.I)
_TAIL = re.compile(r"(?:\s*,\s*|\s+)(?:now|anymore|any\s+more|again|as\s+well|too|please|though|then|for\s+now|thanks|thank\s+you|"
                   r"ok|okay|instead|either|at\s+all|completely|entirely|ever|from\s+now\s+on|today|right\s+away|for\s+me|"
                   r"if\s+you\s+(?:can|could|like|want)|if\s+possible|when\s+you\s+can|at\s+any\s+time|anytime|any\s+time|"
                   r"altogether|yourself|either\s+way|whatever|always|please\s+do)$", re.I)
_EVERYTHING = re.compile(r"^(?:everything(?:\s+(?:i|we)\s+(?:said|told\s+you|asked))?(?:\s+(?:so\s+far|before|earlier))?|all(?:\s+(?:of\s+)?"
                         r"(?:it|them|that|those|the\s+constraints|constraints|restrictions|rules))?|all\s+constraints|"
                         r"every\s+constraint|(?:the\s+)?(?:constraints|restrictions|rules)|every(?:thing)?\s+else|both)$", re.I)
PRONOUNS = {"it", "that", "this", "them", "those", "these", "there", "that one", "this one", "that area", "that thing",
            "the same", "same", "that spot", "that place", "this area", "that stuff", "one", "they", "here"}


def clean_np(phrase: str) -> str:
    """Articles, prepositions and trailing fillers off a noun phrase ("the rug now, please" → "rug")."""
    phrase = re.sub(r"[.!?;:,\"]+", " ", phrase).strip()
    phrase = " ".join(phrase.split())
    changed = True
    while changed:
        before = phrase
        phrase = _TAIL.sub("", phrase).strip(" ,")
        if phrase.lower() not in PRONOUNS:
            phrase = _ARTICLE.sub("", phrase, count=1).strip()
        changed = phrase != before
    return phrase


def split_things(np: str) -> list[str]:
    """The things one noun phrase names: "the dog toys, the laundry and the spill" → three; "the area
    surrounded by caution tape" → one."""
    pieces = re.split(r"\s*,\s*(?:and\s+|or\s+)?|\s+(?:and|or|&|plus|as\s+well\s+as|along\s+with)\s+", np, flags=re.I)
    return [p for p in (clean_np(p) for p in pieces) if p]


def names_everything(phrase: str) -> bool:
    return bool(_EVERYTHING.match(clean_np(phrase)))
