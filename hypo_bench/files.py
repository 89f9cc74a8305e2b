"""Files the harness writes and reads: atomic writes, and state files that never run code on load.

Policy files and checkpoints are ``torch.save`` archives holding *plain data* only: dicts, lists,
tuples, strings, numbers, booleans, None, bytes and tensors. They are read with torch's safe loader
(``weights_only=True``, torch's own allow-list, nothing added), so a crafted file cannot run code or
build objects on load; it is refused with one :class:`HarnessError` line.

Values that are not plain data are stored as tagged dicts and rebuilt on load by this module alone,
from a fixed list of kinds: numpy arrays and scalars (dtype, shape, raw bytes) and gymnasium spaces
(a JSON-able spec, see :func:`space_to_spec`). Anything else is an error at save time.
"""

from __future__ import annotations

import io
import os
import pickle
import pickletools
from collections import OrderedDict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from hypo_bench.registry import HarnessError

TAG = "__plain__"
"""The key marking a dict that stands for a rebuilt value (an array, a space)."""

CONVERT_COMMAND = "python benchmarks/convert_policies.py"
"""Converts files of the unsafe format (before plain data) once; named in the refusal line."""


# ---------------------------------------------------------------------- atomic writes
def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a crash leaves either the old file or the new one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


# Every .pt the harness writes goes through :func:`save_state` (checked plain data), none through torch.save alone.


# ---------------------------------------------------------------------- spaces as data
def space_to_spec(space: gym.Space) -> dict[str, Any]:
    """A JSON-able description of a Box, Discrete, MultiDiscrete or MultiBinary space."""
    if isinstance(space, gym.spaces.Box):
        return {"type": "Box", "low": space.low.tolist(), "high": space.high.tolist(), "shape": list(space.shape),
                "dtype": np.dtype(space.dtype).str}
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, gym.spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "dtype": np.dtype(space.dtype).str}
    if isinstance(space, gym.spaces.MultiBinary):
        return {"type": "MultiBinary", "n": list(np.atleast_1d(space.n).tolist())}
    raise HarnessError(f"cannot store a {type(space).__name__} space as plain data (Box, Discrete, "
                       "MultiDiscrete, MultiBinary)")


def spec_to_space(spec: dict[str, Any]) -> gym.Space:
    """The space :func:`space_to_spec` described."""
    kind = spec.get("type")
    if kind == "Box":
        dtype = np.dtype(spec["dtype"])
        shape = tuple(int(n) for n in spec["shape"])
        low = np.asarray(spec["low"], dtype=dtype).reshape(shape)
        high = np.asarray(spec["high"], dtype=dtype).reshape(shape)
        return gym.spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    if kind == "Discrete":
        return gym.spaces.Discrete(int(spec["n"]), start=int(spec["start"]))
    if kind == "MultiDiscrete":
        return gym.spaces.MultiDiscrete(np.asarray(spec["nvec"]), dtype=np.dtype(spec["dtype"]))
    if kind == "MultiBinary":
        n = [int(k) for k in spec["n"]]
        return gym.spaces.MultiBinary(n[0] if len(n) == 1 else n)
    raise ValueError(f"unknown space type {kind!r}")


# ---------------------------------------------------------------------- plain data <-> values
_SCALARS = (bool, int, float, str, bytes)

def to_plain(obj: Any, where: str = "state") -> Any:
    """``obj`` with every numpy array/scalar and gym space replaced by a tagged plain dict; any other
    type than plain data is a HarnessError naming where it sits."""
    if isinstance(obj, np.ndarray | np.generic):  # first: np.float64 is also a float, but pickles as numpy's
        arr = np.asarray(obj)
        if arr.dtype.hasobject:
            raise HarnessError(f"cannot save {where}: a numpy array of Python objects is not plain data")
        return {TAG: "ndarray" if isinstance(obj, np.ndarray) else "scalar", "dtype": arr.dtype.str,
                "shape": list(arr.shape), "data": np.ascontiguousarray(arr).tobytes()}
    if obj is None or type(obj) in _SCALARS or isinstance(obj, torch.Tensor | torch.Size | torch.dtype):
        return obj  # exact types: a subclass (an IntEnum, a str subclass) would pickle as its own class
    if isinstance(obj, gym.Space):
        return {TAG: "space", "spec": space_to_spec(obj)}
    if type(obj) in (dict, OrderedDict):
        if TAG in obj:
            raise HarnessError(f"cannot save {where}: the key {TAG!r} is reserved")
        out = {k: to_plain(v, f"{where}[{k!r}]") for k, v in obj.items()}
        return OrderedDict(out) if isinstance(obj, OrderedDict) else out
    if type(obj) in (list, tuple):
        items = [to_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return items if isinstance(obj, list) else tuple(items)
    raise HarnessError(f"cannot save {where}: a {type(obj).__module__}.{type(obj).__qualname__} is not plain data")


def from_plain(obj: Any) -> Any:
    """Undo :func:`to_plain`; anything but plain data is refused (the safe loader lets through only
    plain data and tensors, so this is a second check, not the first)."""
    if obj is None or isinstance(obj, bool | int | float | str | bytes | torch.Tensor | torch.Size | torch.dtype):
        return obj
    if isinstance(obj, dict):
        kind = obj.get(TAG)
        if kind in ("ndarray", "scalar"):
            dtype = np.dtype(obj["dtype"])
            if dtype.hasobject:
                raise _NotPlain("a numpy array of Python objects")
            arr = np.frombuffer(obj["data"], dtype=dtype).reshape([int(n) for n in obj["shape"]]).copy()
            return arr if kind == "ndarray" else arr[()]
        if kind == "space":
            return spec_to_space(obj["spec"])
        if kind is not None:
            raise ValueError(f"unknown tagged value {kind!r}")
        out = {k: from_plain(v) for k, v in obj.items()}
        return OrderedDict(out) if isinstance(obj, OrderedDict) else out
    if isinstance(obj, list):
        return [from_plain(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(from_plain(v) for v in obj)
    raise _NotPlain(f"a {type(obj).__module__}.{type(obj).__qualname__}")


class _NotPlain(TypeError):
    """An object the safe loader should not have let through (a process-wide allow-list widened)."""


# ---------------------------------------------------------------------- state files
def save_state(obj: Any, path: Path | str) -> None:
    """Write ``obj`` (plain data, tensors, numpy values, spaces) atomically as a safe state file."""
    buffer = io.BytesIO()
    torch.save(to_plain(obj), buffer)
    data = buffer.getvalue()
    unsafe = _unsafe_names(data)
    if unsafe:  # never write a file the safe loader would refuse
        raise HarnessError(f"cannot save {path}: it would hold objects other than plain data ({unsafe})")
    atomic_write_bytes(Path(path), data)


def load_state(path: Path | str, what: str) -> Any:
    """Read a file written by :func:`save_state` (``what`` names it in errors: "policy file", "checkpoint").

    Never runs code from the file: a file holding anything but plain data is refused with one line."""
    path = Path(path)
    if not path.is_file():
        raise HarnessError(f"no {what} at {path}")
    data = path.read_bytes()  # one read: what is checked is what is loaded
    try:
        raw = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # Refused either way; the line says which: objects it names, or bytes that are no pickle at all.
        names = _unsafe_names(data)
        raise HarnessError(_refusal(path, what, names) if names else f"corrupt {what} {path}: not a torch archive "
                           "of plain data") from None
    except Exception as exc:
        raise HarnessError(f"corrupt {what} {path}: {type(exc).__name__}") from None
    try:
        return from_plain(raw)
    except _NotPlain as exc:
        raise HarnessError(_refusal(path, what, str(exc))) from None
    except (AssertionError, KeyError, TypeError, ValueError) as exc:  # plain data, but malformed tagged values
        raise HarnessError(f"corrupt {what} {path}: {type(exc).__name__}: {exc}") from None


def _unsafe_names(data: bytes) -> str:
    """What the file names beyond torch's safe allow-list, read statically (nothing is unpickled):
    from the archive's pickle, or from a bare pickle; "" if it names nothing (not a pickle at all)."""
    try:
        names = set(torch.serialization.get_unsafe_globals_in_checkpoint(io.BytesIO(data)))
    except Exception:  # not a torch archive: scan it as a bare pickle
        names, strings = set(), []
        try:
            for op, arg, _ in pickletools.genops(data):
                if op.name == "GLOBAL":
                    names.add(str(arg).replace(" ", "."))
                elif op.name == "STACK_GLOBAL" and len(strings) >= 2:
                    names.add(f"{strings[-2]}.{strings[-1]}")
                elif isinstance(arg, str):
                    strings.append(arg)
        except Exception:
            pass  # the bytes stop being a pickle: what was read so far
    names = sorted(names)
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _refusal(path: Path, what: str, detail: str) -> str:
    return (f"refusing to load {what} {path}: it holds code or objects other than plain data ({detail}); "
            f"a hypo-bench file from before the safe format can be converted once, if you trust where it "
            f"came from: {CONVERT_COMMAND} {path}")
