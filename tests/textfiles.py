"""Writing small text fixtures, plain or gzip-compressed by their name."""

import gzip


def write_text(path, text):
    """Write `text` to `path`, gzip-compressed when its name ends in ``.gz``; returns `path`."""
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path
