"""A JSON codec for the stages' results: dataclasses, named tuples, numpy arrays and pandas
tables, turned into plain JSON and back without loss.

No pickle: a cache entry is data only (issue 9: no code from inputs). Decoding builds only
dataclasses and named tuples defined in the ``annulus`` package, found by the name the entry
records, and refuses anything else. Floats keep their exact value (JSON numbers are written
with Python's shortest round-trip repr; NaN and infinities as JSON's common NaN/Infinity
extension); numpy arrays, scalars and table columns keep their dtype.

Tags (a dict with the key ``"__t__"``): ``dc`` dataclass, ``nt`` named tuple, ``tuple``,
``set``, ``dict`` (non-string keys, or a key that is itself ``"__t__"``), ``nd`` array, ``np``
numpy scalar, ``complex``, ``df`` DataFrame, ``series`` Series, ``path``.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import PurePath
from typing import Any

import numpy as np
import pandas as pd

TAG = "__t__"
PACKAGE = "annulus"


def _name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _resolve(name: str) -> type:
    """The annulus class a tag names: a dataclass or a named tuple, nothing else."""
    mod, _, qual = name.partition(":")
    if not (mod == PACKAGE or mod.startswith(PACKAGE + ".")) or not qual:
        raise ValueError(f"refusing to build {name!r}: not an {PACKAGE} class")
    obj: Any = importlib.import_module(mod)
    for part in qual.split("."):
        if part.startswith("__"):
            raise ValueError(f"refusing to build {name!r}")
        obj = getattr(obj, part)
    ok = isinstance(obj, type) and (dataclasses.is_dataclass(obj)
                                    or (issubclass(obj, tuple) and hasattr(obj, "_fields")))
    if not ok:
        raise ValueError(f"refusing to build {name!r}: not a dataclass or named tuple")
    return obj


def _dtype(s: str) -> np.dtype:
    dt = np.dtype(s)
    if dt.kind not in "biufcUSO" or dt.fields is not None:
        raise ValueError(f"unsupported dtype {s!r}")
    return dt


def _column(values) -> dict:
    """A 1-D array-like (numpy or pandas extension) as dtype + list."""
    if isinstance(values, (pd.Series, pd.Index)):
        dtype = values.dtype
        if isinstance(dtype, np.dtype):
            values = values.to_numpy()
        else:
            return {"dtype": str(dtype), "ext": True,
                    "data": [None if v is pd.NA else encode(v) for v in values.astype(object)]}
    arr = np.asarray(values)
    if arr.dtype.kind == "O":
        return {"dtype": "object", "data": [encode(v) for v in arr]}
    if arr.dtype.kind == "c":
        return {"dtype": arr.dtype.str, "re": arr.real.tolist(), "im": arr.imag.tolist()}
    _dtype(arr.dtype.str)
    return {"dtype": arr.dtype.str, "data": arr.tolist()}


def _uncolumn(c: dict):
    if c.get("ext"):
        return pd.array([None if v is None else decode(v) for v in c["data"]], dtype=c["dtype"])
    dt = _dtype(c["dtype"])
    if dt.kind == "O":
        out = np.empty(len(c["data"]), dtype=object)
        for i, v in enumerate(c["data"]):
            out[i] = decode(v)
        return out
    if dt.kind == "c":
        return (np.asarray(c["re"], float) + 1j * np.asarray(c["im"], float)).astype(dt)
    return np.asarray(c["data"], dtype=dt)


def _index(ix: pd.Index):
    if isinstance(ix, pd.MultiIndex):
        raise TypeError("MultiIndex is not supported")
    if isinstance(ix, pd.RangeIndex):
        return {"range": [ix.start, ix.stop, ix.step], "name": encode(ix.name)}
    return {"values": _column(ix), "name": encode(ix.name)}


def _unindex(d: dict) -> pd.Index:
    if "range" in d:
        return pd.RangeIndex(*d["range"], name=decode(d["name"]))
    return pd.Index(_uncolumn(d["values"]), name=decode(d["name"]))


def encode(obj: Any) -> Any:
    """JSON-ready form of obj (raises TypeError for what it cannot carry)."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.generic):
        if isinstance(obj, np.complexfloating):
            return {TAG: "np", "dtype": obj.dtype.str, "v": [float(obj.real), float(obj.imag)]}
        _dtype(obj.dtype.str)
        return {TAG: "np", "dtype": obj.dtype.str, "v": obj.item()}
    if isinstance(obj, (int, float)):
        return obj
    if isinstance(obj, complex):
        return {TAG: "complex", "v": [obj.real, obj.imag]}
    if isinstance(obj, PurePath):
        return {TAG: "path", "v": str(obj)}
    if isinstance(obj, np.ndarray):
        flat = _column(obj.reshape(-1))
        return {TAG: "nd", "shape": list(obj.shape), **flat}
    if isinstance(obj, pd.DataFrame):
        if not obj.columns.is_unique:
            raise TypeError("DataFrame with repeated column names")
        return {TAG: "df", "columns": [encode(c) for c in obj.columns],
                "data": [_column(obj.iloc[:, i]) for i in range(obj.shape[1])],
                "index": _index(obj.index)}
    if isinstance(obj, pd.Series):
        return {TAG: "series", "name": encode(obj.name), "data": _column(obj),
                "index": _index(obj.index)}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {TAG: "dc", "cls": _name(type(obj)),
                "f": {f.name: encode(getattr(obj, f.name)) for f in dataclasses.fields(obj)}}
    if isinstance(obj, tuple) and hasattr(obj, "_fields"):
        return {TAG: "nt", "cls": _name(type(obj)), "v": [encode(v) for v in obj]}
    if isinstance(obj, tuple):
        return {TAG: "tuple", "v": [encode(v) for v in obj]}
    if isinstance(obj, list):
        return [encode(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return {TAG: "set", "frozen": isinstance(obj, frozenset),
                "v": [encode(v) for v in sorted(obj, key=repr)]}
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj) and TAG not in obj:
            return {k: encode(v) for k, v in obj.items()}
        return {TAG: "dict", "v": [[encode(k), encode(v)] for k, v in obj.items()]}
    raise TypeError(f"cannot cache a {type(obj).__module__}.{type(obj).__qualname__}")


def decode(data: Any) -> Any:
    """The object `encode` made data from (raises ValueError on anything unexpected)."""
    if isinstance(data, list):
        return [decode(v) for v in data]
    if not isinstance(data, dict):
        return data
    tag = data.get(TAG)
    if tag is None:
        return {k: decode(v) for k, v in data.items()}
    if tag == "np":
        dt = _dtype(data["dtype"])
        v = data["v"]
        return dt.type(complex(*v)) if dt.kind == "c" else dt.type(v)
    if tag == "complex":
        return complex(*data["v"])
    if tag == "path":
        from pathlib import Path

        return Path(data["v"])
    if tag == "nd":
        return _uncolumn(data).reshape(data["shape"])
    if tag == "df":
        cols = [decode(c) for c in data["columns"]]
        index = _unindex(data["index"])
        df = pd.DataFrame({i: _uncolumn(c) for i, c in enumerate(data["data"])}, index=index)
        df.columns = pd.Index(cols) if cols else df.columns
        return df
    if tag == "series":
        return pd.Series(_uncolumn(data["data"]), index=_unindex(data["index"]),
                         name=decode(data["name"]))
    if tag == "dc":
        cls = _resolve(data["cls"])
        if not dataclasses.is_dataclass(cls):
            raise ValueError(f"{data['cls']} is not a dataclass")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        vals = {k: decode(v) for k, v in data["f"].items()}
        if set(vals) != set(fields):
            raise ValueError(f"{data['cls']}: fields changed since the entry was written")
        obj = cls(**{k: v for k, v in vals.items() if fields[k].init})
        for k, v in vals.items():
            if not fields[k].init:
                object.__setattr__(obj, k, v)
        return obj
    if tag == "nt":
        cls = _resolve(data["cls"])
        if dataclasses.is_dataclass(cls):
            raise ValueError(f"{data['cls']} is not a named tuple")
        return cls(*[decode(v) for v in data["v"]])
    if tag == "tuple":
        return tuple(decode(v) for v in data["v"])
    if tag == "set":
        s = {decode(v) for v in data["v"]}
        return frozenset(s) if data.get("frozen") else s
    if tag == "dict":
        return {decode(k): decode(v) for k, v in data["v"]}
    raise ValueError(f"unknown tag {tag!r}")


def dumps(obj: Any, **kw) -> str:
    return json.dumps(encode(obj), **kw)


def loads(text: str) -> Any:
    return decode(json.loads(text))
