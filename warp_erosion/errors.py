"""Bad input of any kind is an :class:`InputError`: every face (API, CLI, bench, study) reports
it as one line naming the key, the value and what was expected (the CLIs exit with 2)."""

from __future__ import annotations

import re

__all__ = ["InputError", "one_line"]


def one_line(text: str) -> str:
    """``text`` with every run of line breaks (and the indentation after them) made one space."""
    return re.sub(r"\s*[\r\n]+\s*", " ", str(text)).strip()


class InputError(ValueError):
    """Invalid input; the message is always one line (line breaks from quoted values or from a
    library's error text are folded into spaces)."""

    def __init__(self, message: str):
        super().__init__(one_line(message))
