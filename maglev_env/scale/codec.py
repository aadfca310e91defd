"""Results as data: a result tree written as an ``.npz`` of plain arrays and read back exactly, no pickles.

:func:`encode` turns a tree into a JSON skeleton and a list of numeric, bool or str numpy arrays;
:func:`decode` rebuilds the same tree: the same types all the way down (int vs float, tuple vs list, numpy
scalars of their dtype, dict key order), arrays of the same dtype, shape and bytes. :func:`pack` puts the
skeleton with a header (a chunk's job key, index and bounds) in a 0-d unicode array beside the arrays, and
:func:`unpack` reads it with ``np.load(..., allow_pickle=False)``: a chunk folder holds data only, so loading
a file someone put there can run no code.

What a tree may hold: None, bool, int, float, complex, str; lists, tuples and dicts of those (keys any such
value); numpy scalars and arrays of kinds bool, int, uint, float, complex and str; object arrays whose
elements are scalars (encoded one by one, restored as object arrays); and dataclasses of this package (module
``maglev_env.*``), rebuilt by their constructor from their init fields. Anything else is refused with a
:class:`CodecError` when written (a new result type fails loudly) and when read (the file is damaged).
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
import sys
import zipfile
import zlib
from typing import Any

import numpy as np

PACKAGE_PREFIX = "maglev_env."
"""Modules whose dataclasses a tree may hold."""
ARRAY_KINDS = frozenset("biufcU")
"""numpy dtype kinds stored as arrays: bool, int, uint, float, complex, str."""
META = "meta"
"""The npz entry holding the header and skeleton (a 0-d unicode array)."""


class CodecError(ValueError):
    """A value that is not data this codec writes, or a file that is not data it wrote."""


def encode(value: Any) -> tuple[Any, list[np.ndarray]]:
    """``(skeleton, arrays)``: ``skeleton`` plain JSON, ``arrays`` numeric, bool or str numpy arrays."""
    arrays: list[np.ndarray] = []
    return _encode(value, arrays, "result"), arrays


def decode(skeleton: Any, arrays: list[np.ndarray]) -> Any:
    """The tree :func:`encode` made ``(skeleton, arrays)`` of (:class:`CodecError` for anything else)."""
    try:
        return _decode(skeleton, arrays)
    except CodecError:
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:  # (a malformed skeleton)
        raise CodecError(f"not a skeleton this codec wrote ({type(exc).__name__}: {exc})") from None


def pack(value: Any, header: dict[str, Any]) -> bytes:
    """``value`` and a JSON ``header`` as the bytes of an ``.npz`` of plain arrays."""
    skeleton, arrays = encode(value)
    meta = json.dumps({"header": header, "skeleton": skeleton}, ensure_ascii=False, allow_nan=False)
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **{META: np.array(meta, dtype=str)}, **_entries(arrays))
    return buffer.getvalue()


def unpack(data: bytes) -> tuple[dict[str, Any], Any]:
    """``(header, value)`` of :func:`pack`'s bytes, read without pickles (:class:`CodecError` if not such data)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            names = set(archive.files)
            meta = archive[META] if META in names else None
            if meta is None or meta.shape != () or meta.dtype.kind != "U":
                raise CodecError(f"no 0-d unicode {META!r} entry")
            document = json.loads(str(meta[()]))
            if not isinstance(document, dict) or not isinstance(document.get("header"), dict):
                raise CodecError("its meta entry is not a header and skeleton")
            entries = [_entry(i) for i in range(len(names) - 1)]
            if set(entries) != names - {META}:
                raise CodecError(f"entries {sorted(names)} are not {META} and a0, a1, ...")
            arrays = [archive[name] for name in entries]
    except CodecError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:  # (incl. pickles)
        raise CodecError(f"not an npz of plain arrays ({type(exc).__name__}: {exc})") from None
    return document["header"], decode(document["skeleton"], arrays)


def _entry(index: int) -> str:
    """The npz name of the skeleton's array ``index``."""
    return f"a{index}"


def _entries(arrays: list[np.ndarray]) -> dict[str, np.ndarray]:
    return {_entry(i): array for i, array in enumerate(arrays)}


def _float_bits(value: float) -> str:
    return struct.pack(">d", value).hex()


def _float_of(bits: Any) -> float:
    if not isinstance(bits, str) or len(bits) != 16:
        raise CodecError(f"not a float's 16 hex digits: {bits!r}")
    try:
        return struct.unpack(">d", bytes.fromhex(bits))[0]
    except ValueError:
        raise CodecError(f"not a float's 16 hex digits: {bits!r}") from None


def _store(array: np.ndarray, arrays: list[np.ndarray], where: str) -> int:
    if array.dtype.kind not in ARRAY_KINDS or array.dtype.fields is not None:
        raise CodecError(f"{where}: arrays of dtype {array.dtype} are not data this codec writes")
    arrays.append(array)
    return len(arrays) - 1


def _encode(value: Any, arrays: list[np.ndarray], where: str) -> Any:
    """The skeleton node of ``value``: JSON null, bool, int and str as they are; every other kind tagged."""
    kind = type(value)
    if value is None or kind in (bool, int, str):
        return value
    if kind is float:
        return {"float": _float_bits(value)}
    if kind is complex:
        return {"complex": [_float_bits(value.real), _float_bits(value.imag)]}
    if isinstance(value, np.ndarray) and kind is np.ndarray:
        if value.dtype == object:
            elements = [_encode_element(value[i], arrays, f"{where}[{i}]") for i in np.ndindex(value.shape)]
            return {"objects": elements, "shape": list(value.shape)}
        return {"array": _store(value, arrays, where)}
    if isinstance(value, np.generic):
        return {"scalar": _store(np.asarray(value), arrays, where)}
    if kind is list:
        return {"list": [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]}
    if kind is tuple:
        return {"tuple": [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]}
    if kind is dict:
        return {
            "dict": [
                [_encode(k, arrays, f"{where} key"), _encode(v, arrays, f"{where}[{k!r}]")] for k, v in value.items()
            ]
        }
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        name = f"{kind.__module__}:{kind.__qualname__}"
        if not kind.__module__.startswith(PACKAGE_PREFIX) or "<" in kind.__qualname__:
            raise CodecError(f"{where}: {name} is a dataclass outside maglev_env; the codec writes only the package's")
        fields = {
            f.name: _encode(getattr(value, f.name), arrays, f"{where}.{f.name}")
            for f in dataclasses.fields(value)
            if f.init
        }
        return {"dataclass": name, "fields": fields}
    raise CodecError(f"{where}: a {kind.__module__}.{kind.__qualname__} is not data this codec writes")


def _encode_element(value: Any, arrays: list[np.ndarray], where: str) -> Any:
    """An object array's element: a scalar only (a container in a cell would not come back as that cell)."""
    if isinstance(value, (list, tuple, dict, np.ndarray)) or dataclasses.is_dataclass(value):
        raise CodecError(f"{where}: an object array may hold scalars only, not a {type(value).__name__}")
    return _encode(value, arrays, where)


def _array(arrays: list[np.ndarray], index: Any) -> np.ndarray:
    if type(index) is not int or not 0 <= index < len(arrays):
        raise CodecError(f"the skeleton names array {index!r} of {len(arrays)}")
    array = arrays[index]
    if array.dtype.kind not in ARRAY_KINDS or array.dtype.fields is not None:
        raise CodecError(f"array {index} is of dtype {array.dtype}, not data this codec writes")
    return array


def _decode(node: Any, arrays: list[np.ndarray]) -> Any:
    if node is None or type(node) in (bool, int, str):
        return node
    if type(node) is not dict or len(node) not in (1, 2):
        raise CodecError(f"not a skeleton node: {node!r:.80}")
    tag = next(iter(node))
    body = node[tag]
    if tag == "float" and len(node) == 1:
        return _float_of(body)
    if tag == "complex" and len(node) == 1:
        real, imag = body
        return complex(_float_of(real), _float_of(imag))
    if tag == "array" and len(node) == 1:
        return _array(arrays, body)
    if tag == "scalar" and len(node) == 1:
        scalar = _array(arrays, body)
        if scalar.shape != ():
            raise CodecError(f"scalar {body} is an array of shape {scalar.shape}")
        return scalar[()]
    if tag == "objects" and set(node) == {"objects", "shape"}:
        shape = tuple(node["shape"])
        if not all(type(n) is int and n >= 0 for n in shape):
            raise CodecError(f"not a shape: {node['shape']!r}")
        out = np.empty(shape, dtype=object)
        indices = list(np.ndindex(shape))
        if len(indices) != len(body):
            raise CodecError(f"{len(body)} elements for an object array of shape {shape}")
        for index, element in zip(indices, body, strict=True):
            value = _decode(element, arrays)
            if isinstance(value, (list, tuple, dict, np.ndarray)) or dataclasses.is_dataclass(value):
                raise CodecError("an object array element that is not a scalar")
            out[index] = value
        return out
    if tag == "list" and len(node) == 1:
        return [_decode(v, arrays) for v in body]
    if tag == "tuple" and len(node) == 1:
        return tuple(_decode(v, arrays) for v in body)
    if tag == "dict" and len(node) == 1:
        return {_decode(k, arrays): _decode(v, arrays) for k, v in body}
    if tag == "dataclass" and set(node) == {"dataclass", "fields"}:
        cls = _dataclass(body)
        fields = node["fields"]
        if type(fields) is not dict:
            raise CodecError(f"the fields of {body} are not a mapping")
        expected = {f.name for f in dataclasses.fields(cls) if f.init}
        if set(fields) != expected:
            raise CodecError(f"{body} has init fields {sorted(expected)}, the skeleton gives {sorted(fields)}")
        values = {name: _decode(v, arrays) for name, v in fields.items()}
        try:
            return cls(**values)
        except Exception as exc:  # (its own checks refuse the values: not what the codec wrote)
            raise CodecError(f"{body} refuses the values read ({type(exc).__name__}: {exc})") from None
    raise CodecError(f"not a skeleton node: {node!r:.80}")


def _dataclass(name: Any) -> type:
    """The dataclass ``"module:qualname"`` names, only of this package's modules already imported (the job
    that reads its chunks imported the types it returns): nothing is imported or run for a file."""
    if type(name) is not str or ":" not in name:
        raise CodecError(f"not a class name: {name!r}")
    module_name, qualname = name.split(":", 1)
    if not module_name.startswith(PACKAGE_PREFIX) or "<" in qualname:
        raise CodecError(f"{name}: the codec reads only maglev_env's dataclasses")
    target: Any = sys.modules.get(module_name)
    try:
        for part in qualname.split("."):
            target = getattr(target, part)
    except AttributeError:
        raise CodecError(f"{name}: no such class among the modules imported") from None
    if not isinstance(target, type) or not dataclasses.is_dataclass(target) or target.__module__ != module_name:
        raise CodecError(f"{name} is not a dataclass of maglev_env")
    return target
