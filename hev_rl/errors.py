"""The one exception type that reaches users.

Everything a user can get wrong (a vehicle name, a CSV file, an override) raises `HevRlError`
with a message that names the problem and the allowed values. The CLI prints it on one line and
exits with status 2; anything else escaping is a bug and keeps its traceback.
"""


class HevRlError(ValueError):
    """A user-facing error: bad input, not a bug."""


def closest(name: str, allowed: list[str], n: int = 3) -> str:
    """A 'did you mean' suffix for an unknown `name`, or '' when nothing is close."""
    import difflib

    hits = difflib.get_close_matches(name, list(dict.fromkeys(allowed)), n=n, cutoff=0.6)
    return f" (did you mean {', '.join(hits)}?)" if hits else ""


def finite_nonnegative(label: str, value: object) -> float:
    """`value` as a finite number >= 0, or a one-line error naming `label` (e.g. reward.a1)."""
    import math

    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise HevRlError(f"{label}={value!r} is not a number") from None
    if not math.isfinite(number) or number < 0:
        raise HevRlError(f"{label}={value}: must be a finite number >= 0")
    return number
