"""The errors and error-message helpers every layer may use: the command line's
UsageError and the did-you-mean suggestion of unknown names."""

import difflib
import re


class UsageError(Exception):
    """A bad command-line option value; the message names the option and its allowed
    range. Reported on one line with exit code 2 (argparse's code for usage errors).
    `see`: where the user reads about it (default: the subcommand's --help)."""

    def __init__(self, message: str, see: str | None = None):
        super().__init__(message)
        self.see = see


def did_you_mean(value, choices) -> str:
    """' (did you mean 'x'?)' for the closest of `choices` to `value`, else ''."""
    close = difflib.get_close_matches(str(value), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def with_suggestion(message: str) -> str:
    """An "'value' ... allowed [choices]" message with a did-you-mean appended (the enum
    checks live in each config's Validate; this adds the suggestion to all of them)."""
    m = re.search(r"'([^']*)'[^\[]*(?:allowed|have|are) \[([^\]]*)\]", message)
    if not m or "did you mean" in message:
        return message
    choices = re.findall(r"'([^']*)'", m.group(2))
    return message + did_you_mean(m.group(1), choices)
