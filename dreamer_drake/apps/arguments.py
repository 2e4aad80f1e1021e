"""The one argument style of the subcommands: numeric options are range-checked by
their argparse type (`number`), so every bad value is reported by argparse in one form."""

import argparse


def number(kind=float, *, low=None, high=None, low_open=False, unit=""):
    """An argparse type: a finite number of `kind` in [low, high] ((low, high] when
    low_open), so that every numeric option is range-checked in one form:
    "argument --x: 'v' is out of range [low, high] unit"."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"'{text}' is not {'an integer' if kind is int else 'a number'}") from None
        bad = value != value or value in (float("inf"), float("-inf")) or \
            (low is not None and (value <= low if low_open else value < low)) or \
            (high is not None and value > high)
        if bad:
            lo = "(" if low_open else "["
            span = f"{lo}{'-inf' if low is None else low}, " + \
                ("inf)" if high is None else f"{high}]")
            raise argparse.ArgumentTypeError(
                f"{text} is out of range {span}{' ' + unit if unit else ''}")
        return value
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse
