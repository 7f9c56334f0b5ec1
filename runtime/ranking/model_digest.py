"""The digest beside every ranking model: ``MODEL.onnx.sha256`` holds the SHA-256 of the model file's bytes.

The ranker reads the model's bytes once, checks them against the digest and builds its session from those same
bytes; a model without a digest file, or whose bytes differ from it (a flipped bit, a truncated copy, an edit), is
refused with its path. ``cograsp export`` writes the digest with the model; for a model made otherwise::

    python -m cograsp.runtime.ranking.model_digest models/ce_planner.onnx models/ce_synthetic.onnx

The file reads like ``sha256sum`` output (``HEX  NAME``), so ``sha256sum -c MODEL.onnx.sha256`` checks it too.
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import ModelError

SUFFIX = ".sha256"
_LINE = re.compile(r"([0-9a-f]{64})  (\S.*)\n?")


def digest_path(model: str | Path) -> Path:
    """Where the digest of ``model`` lives: beside it, ``.sha256`` appended to its name."""
    model = Path(model)
    return model.with_name(model.name + SUFFIX)


def write_digest(model: str | Path) -> Path:
    """Write the digest file of ``model`` (atomically) and return its path."""
    model = Path(model)
    line = f"{hashlib.sha256(model.read_bytes()).hexdigest()}  {model.name}\n"
    return atomic_write_bytes(digest_path(model), line.encode())


def check_digest(model: str | Path, data: bytes) -> str:
    """The SHA-256 of ``data``, the bytes read from ``model``; :class:`ModelError` naming the model unless its
    digest file exists, is well formed, names it and holds that digest."""
    model = Path(model)
    side = digest_path(model)
    hint = f"write it with `python -m cograsp.runtime.ranking.model_digest {model}` if the model is the one you meant"
    if not side.is_file():
        raise ModelError(f"{model}: no digest file {side.name} beside it; a model is used only with its digest"
                         f" ({hint})")
    m = _LINE.fullmatch(side.read_text(errors="replace"))
    if m is None or m.group(2) != model.name:
        raise ModelError(f"{model}: digest file {side} is not one line 'SHA256  {model.name}'")
    actual = hashlib.sha256(data).hexdigest()
    if actual != m.group(1):
        raise ModelError(f"{model}: its bytes do not match its digest (sha256 {actual[:16]}..., {side.name} says"
                         f" {m.group(1)[:16]}...): the file is damaged or was changed after it was written; {hint}")
    return actual


def main(argv: list[str] | None = None) -> int:
    paths = sys.argv[1:] if argv is None else argv
    if not paths:
        print("usage: python -m cograsp.runtime.ranking.model_digest MODEL.onnx ...", file=sys.stderr)
        return 2
    for p in paths:
        if not Path(p).is_file():
            print(f"{p}: no such file", file=sys.stderr)
            return 2
        print(f"wrote {write_digest(p)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
