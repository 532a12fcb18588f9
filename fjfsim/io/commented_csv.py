"""CSV text with comment lines: the format of fjfsim's shipped tables and of the files users hand in.

A line whose first non-blank character is ``#`` is a comment and blank lines are skipped, anywhere in
the file (``pandas.read_csv(path, comment="#")`` reads the shipped tables the same way).
"""

from __future__ import annotations

import csv


def comment_free_lines(text: str) -> list[str]:
    """The lines of ``text`` that are neither blank nor ``#`` comments, in order."""
    return [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def read_commented_csv(text: str) -> csv.DictReader:
    """A :class:`csv.DictReader` over the comment-free lines of ``text`` (its first such line is the header;
    ``fieldnames`` is None when there is none)."""
    return csv.DictReader(comment_free_lines(text))
