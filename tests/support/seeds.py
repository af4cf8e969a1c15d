"""The seeds of ``global_random_seed`` (the fixture in ``tests/conftest.py``, whose docstring says what
``KICKCTL_TESTS_GLOBAL_RANDOM_SEED`` may name)."""

from __future__ import annotations

#: The seed of ``global_random_seed`` when ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED`` is not set.
DEFAULT_SEED = 42
#: The seeds ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED=all`` runs.
ALL_SEEDS = range(100)
SEED_VARIABLE = "KICKCTL_TESTS_GLOBAL_RANDOM_SEED"


def parse_seeds(text: str | None) -> list[int]:
    """The seeds a value of ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED`` names (see ``tests/conftest.py``'s docstring)."""
    text = (text or "").strip()
    if not text:
        return [DEFAULT_SEED]
    if text.lower() == "all":
        return list(ALL_SEEDS)
    seeds: list[int] = []
    for item in text.split(","):
        a, sep, b = item.strip().partition("-")
        try:
            lo = int(a)
            hi = int(b) if sep else lo
        except ValueError:
            raise ValueError(f"{SEED_VARIABLE}={text!r}: expected 'all', a seed, a range 'A-B' or a list of "
                             "them separated by commas") from None
        if lo < 0 or hi < lo:
            raise ValueError(f"{SEED_VARIABLE}={text!r}: a range must be 'A-B' with 0 <= A <= B")
        seeds.extend(s for s in range(lo, hi + 1) if s not in seeds)
    return seeds
