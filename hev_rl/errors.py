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
