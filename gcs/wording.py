"""Grammatical counts for what gcs prints: ``count(1, "mismatch")`` → ``"1 mismatch"``."""

from __future__ import annotations

_IRREGULAR = {"entry": "entries", "mismatch": "mismatches", "body": "bodies", "try": "tries"}


def count(n: int, one: str, many: str | None = None) -> str:
    """``n`` and the noun, singular for exactly one (``count(2, "leg")`` → ``"2 legs"``)."""
    if n == 1:
        return f"{n} {one}"
    return f"{n} {many or _IRREGULAR.get(one) or (one + 'es' if one.endswith(('s', 'x', 'ch', 'sh')) else one + 's')}"
