"""Small helpers for the calibration figures (matplotlib is imported only when a figure is made)."""

from __future__ import annotations


def fit_title(target, text: str, fontsize: float = 10) -> None:
    """Set a title wrapped to the width it has: a figure's suptitle, or an axes' title."""
    import textwrap

    from matplotlib.figure import Figure

    if isinstance(target, Figure):
        width = target.get_figwidth()
    else:
        width = target.get_position().width * target.figure.get_figwidth()
    chars = max(int(width * 72 / (0.6 * fontsize)), 10)
    wrapped = "\n".join(textwrap.wrap(text, chars))
    if isinstance(target, Figure):
        target.suptitle(wrapped, fontsize=fontsize)
    else:
        target.set_title(wrapped, fontsize=fontsize)
