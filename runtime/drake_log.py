"""The level of pydrake's ``drake`` logger, set in one place.

pydrake sets that logger to INFO when it is first imported, so a level set before the import does not hold:
:func:`quiet_drake` imports pydrake first. :func:`drake_errors_only` raises the level to ERROR for a block (a
solver call whose warnings are expected and handled) and puts it back after.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

DRAKE_LOGGER = "drake"


def quiet_drake(verbose: bool = False, import_pydrake: bool = True) -> None:
    """The ``drake`` logger at WARNING (INFO when ``verbose``), after importing pydrake unless ``import_pydrake`` is
    False (the CLI's start, which must not pay for pydrake: a later first import of it sets INFO again)."""
    if import_pydrake:
        import pydrake.common  # noqa: F401  (sets the logger to INFO when first imported)
    logging.getLogger(DRAKE_LOGGER).setLevel(logging.INFO if verbose else logging.WARNING)


@contextlib.contextmanager
def drake_errors_only() -> Iterator[None]:
    """Inside: the ``drake`` logger passes on errors only (at least ERROR); after: its level as it was."""
    log = logging.getLogger(DRAKE_LOGGER)
    level = log.level
    log.setLevel(max(level, logging.ERROR))
    try:
        yield
    finally:
        log.setLevel(level)
