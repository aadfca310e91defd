"""Saving results: atomic writes, strict JSON and provenance, shared by every command that writes files."""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write through a temporary file in the same folder and rename it into place: a crash never leaves a
    half-written file, and an existing one stays intact until the new one is complete."""
    return write_bytes_atomic(path, text.encode())


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """:func:`write_text_atomic` for bytes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path


def json_safe(value: Any) -> Any:
    """``value`` with NumPy scalars and arrays made plain, tuples made lists, and non-finite floats (NaN,
    infinities) made ``None``, so the result is strict JSON (RFC 8259) that any parser reads."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(document: Any) -> str:
    """Strict, indented JSON of ``document`` (see :func:`json_safe`)."""
    return json.dumps(json_safe(document), indent=2, allow_nan=False) + "\n"


def git_revision() -> str | None:
    """The package checkout's git revision, ``-dirty`` if tracked files changed; ``None`` outside git."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=False
        )
        if head.returncode != 0:
            return None
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("-dirty" if status.stdout.strip() else "")
