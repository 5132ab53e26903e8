"""Verdicts over replicate sets: how sure a conclusion is.

The system is chaotic, so a verdict drawn from one set of starts may not be drawn from
another. A study is run in R *replicate sets* (pistonnes.studies.reproduction.studies.replicate_set:
set j with ``[solver] start_seed`` = j, independent starts), each judged exactly as one
reproduction would be. The rule, written before looking at any number:

- a conclusion is the common one where every set draws it ("disagrees in 3 of 3
  replicate sets");
- otherwise it is **undecided**, and its stability says how the sets split ("undecided:
  agrees in 2; partly in 1 (of 3 replicate sets)").

The same rule serves any conclusion written as a short text (a claim's verdict, a
question's "better than", a pick's name). Host-side, no Warp, no files.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

UNDECIDED = "undecided"
ORDER = ("agrees", "partly", "disagrees")  # how a claim's verdicts are listed where the sets split


@dataclass(frozen=True)
class Combined:
    """A conclusion over replicate sets: the common one or UNDECIDED, each set's, and
    the stability in words."""

    verdict: str
    per_set: tuple[str, ...]
    stability: str

    @property
    def decided(self) -> bool:
        return self.verdict != UNDECIDED


def sets_text(n: int, what: str = "replicate set") -> str:
    """ "1 replicate set", "3 replicate sets"."""
    return f"{n} {what}" + ("" if n == 1 else "s")


def combine(per_set: Sequence[str], what: str = "replicate set") -> Combined:
    """The conclusion over the sets' own ``per_set`` (one per replicate set, at least
    one): common where all sets agree, else UNDECIDED; the split listed most frequent
    first (claims' verdicts in ORDER on a tie, others in the order the sets drew them).
    ``what`` names a set in the stability's words ("fresh set")."""
    per_set = tuple(str(v) for v in per_set)
    if not per_set:
        raise ValueError("no replicate set to combine")
    n = len(per_set)
    counts = Counter(per_set)
    if len(counts) == 1:
        return Combined(per_set[0], per_set, f"{per_set[0]} in {n} of {sets_text(n, what)}")
    first = {v: per_set.index(v) for v in counts}
    rank = {v: (ORDER.index(v) if v in ORDER else len(ORDER) + first[v]) for v in counts}
    split = sorted(counts, key=lambda v: (-counts[v], rank[v]))
    text = "; ".join(f"{v} in {counts[v]}" for v in split)
    return Combined(UNDECIDED, per_set, f"{UNDECIDED}: {text} (of {sets_text(n, what)})")
