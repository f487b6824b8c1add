"""Reading the JSON sidecars that describe a saved file (a dataset's ``.npz``, a model's ``.pt``).

A sidecar is a JSON object with a ``format`` name and a ``schema_version``; :func:`read_sidecar`
opens one and checks both, so every loader refuses a wrong or stale file with the same messages.
They are written with :mod:`dgenv.atomic`.
"""

from __future__ import annotations

import json
from pathlib import Path


def read_sidecar(path, fmt: str, version: int) -> dict:
    """The JSON object in ``path``, after checking its ``format`` is ``fmt`` and its
    ``schema_version`` is ``version``.

    Raises ValueError starting with the bad field and naming the file: ``path`` (no such file),
    ``sidecar`` (not valid JSON), ``format`` (not a JSON object, or another format) or
    ``schema_version`` (another version).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: {path} does not exist")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"sidecar: {path} is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"format: {path} is not a {fmt} sidecar (it holds a JSON {type(meta).__name__}, "
                         "not an object)")
    if meta.get("format") != fmt:
        raise ValueError(f"format: {path} is not a {fmt} sidecar (its format is {meta.get('format')!r})")
    if meta.get("schema_version") != version:
        raise ValueError(f"schema_version: {path} has {meta.get('schema_version')!r}, this code reads {version}")
    return meta
