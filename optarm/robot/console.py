"""What native parsers print: urdfdom writes its errors to the process's stderr.

`parser_console` captures them while a parser runs, so that the user sees one message of
optarm's (`parser_reason` takes the parser's own first error line into it).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator

__all__ = ["parser_console", "parser_reason"]


@contextlib.contextmanager
def parser_console() -> Iterator[list[str]]:
    """Capture what native parsers write to the process's stderr (file descriptor 2).

    urdfdom prints its errors there (several lines each) before Pinocchio raises; the lines are
    collected into the yielded list instead, so that the user sees one message of optarm's.
    """
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):   # no usable descriptor 2: nothing to capture
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(line.strip() for line in sink.read().decode(errors="replace")
                         .splitlines() if line.strip())


def parser_reason(error: BaseException, console: list[str]) -> str:
    """The parser's own first error line (urdfdom's), else its exception, in one line."""
    first = next((line.removeprefix("Error:").strip() for line in console
                  if line.startswith("Error:")), "")
    message = " ".join(str(error).split())
    return f"{first} ({message})" if first else message
