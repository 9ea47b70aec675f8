"""The child-process side of the hostile-input fuzzer (``tests/fuzz/test_fuzz.py``).

Every call runs here, in a process of its own started with ``spawn``, so that an abort (a
failed allocation, a Rust panic outside ``catch_unwind``) or a hang kills only the worker: the
parent sees a dead or silent pipe and reports the call. The worker builds valid fixtures once,
takes a *call table* entry (a valid baseline call of a public function), replaces one argument
by a hostile value (:func:`hostile_value`), calls, and returns a verdict: what the call raised
or returned, and which invariant it broke.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
import traceback
import types
import warnings
from typing import Any

import numpy as np

# --------------------------------------------------------------------------------------------
# hostile values (deterministic from a small spec, so the parent can draw specs and the child
# rebuild the value)
# --------------------------------------------------------------------------------------------

ARRAY_MUTATIONS = (
    "drop_col",
    "add_axis",
    "flatten",
    "empty",
    "one_row",
    "empty_2d",
    "nan",
    "inf",
    "neg_inf",
    "big",
    "neg_big",
    "tiny",
    "zero_elem",
    "scale_big",
    "scale_tiny",
    "max_elem",
    "max_all",
    "subnormal_sq",
    "zeros",
    "float32",
    "big_endian",
    "fortran",
    "strided",
    "object",
    "complex",
    "string",
    "int",
    "bool",
    "list",
    "scalar",
    "none",
    "drop_row",
    "add_row",
    "all_nan",
    "nan_row",
    "neg_zero",
    "read_only",
    "float16",
    "uint8",
    "zero_d",
    "trailing_axis",
)
SCALAR_MUTATIONS = (
    "zero",
    "neg",
    "inf",
    "neg_inf",
    "nan",
    "big",
    "neg_big",
    "tiny",
    "huge_int",
    "giga",
    "bool",
    "none",
    "string",
    "list",
    "float32",
    "array",
    "neg_zero",
    "complex",
    "half",
    "np_int",
    "zero_d",
)
STRING_MUTATIONS = ("empty", "junk", "long", "none", "int", "upper", "bytes", "padded", "nul")
BOOL_MUTATIONS = ("none", "int0", "int1", "string", "np_bool", "float", "array", "np_int")
#: For an argument that is one of imuflow's own objects (settings, a filter, a motion, a recording):
#: something else in its place.
OBJECT_MUTATIONS = ("none", "string", "int", "float", "object", "class")


#: For an optional argument left at None: values of the wrong kind or out of any range.
NONE_MUTATIONS = ("string", "nan", "neg", "zero", "huge", "nan_row", "object", "empty_list")


def _imuflow_object(x: Any) -> bool:
    return type(x).__module__.startswith("imuflow") and not isinstance(x, type)


def hostile_value(base: Any, kind: str, where: int = 0) -> Any:
    """``base`` (a valid argument) turned hostile by mutation ``kind``; ``where`` picks the
    element for single-element mutations."""
    if isinstance(base, np.ndarray):
        return _hostile_array(base, kind, where)
    if isinstance(base, (bool, np.bool_)):
        return {
            "none": None,
            "int0": 0,
            "int1": 1,
            "string": "yes",
            "np_bool": np.bool_(not base),
            "float": 1.0,
            "array": np.array([bool(base)]),
            "np_int": np.int64(1),
        }[kind]
    if isinstance(base, str):
        return {
            "empty": "",
            "junk": "no-such-name",
            "long": "Z" * 10_000,
            "none": None,
            "int": 5,
            "upper": base.upper() + "X",
            "bytes": base.encode(),
            "padded": f" {base} ",
            "nul": base + "\0",
        }[kind]
    if isinstance(base, (int, float, np.integer, np.floating)):
        integral = isinstance(base, (int, np.integer))
        table = {
            "zero": 0 if integral else 0.0,
            "neg": -1 if integral else -1.0,
            "inf": math.inf,
            "neg_inf": -math.inf,
            "nan": math.nan,
            "big": 1e300,
            "neg_big": -1e300,
            "tiny": 1e-300,
            "huge_int": 10**30,
            "giga": 10**9,
            "bool": True,
            "none": None,
            "string": "1",
            "list": [base],
            "float32": np.float32(base),
            "array": np.full(3, base),
            "neg_zero": -0.0,
            "complex": complex(base, 0.0),
            # an integer setting given a fraction, a float one given half of itself
            "half": base + 0.5 if integral else base / 2,
            "np_int": np.int64(round(base)) if math.isfinite(base) else np.int64(1),
            "zero_d": np.array(base),
        }
        return table[kind]
    if base is None:
        return {
            "string": "abc",
            "nan": math.nan,
            "neg": -1.0,
            "zero": 0,
            "huge": 1e300,
            "nan_row": np.full(3, np.nan),
            "object": object(),
            "empty_list": [],
        }[kind]
    if _imuflow_object(base):
        return {
            "none": None,
            "string": type(base).__name__.lower(),
            "int": 1,
            "float": 1.0,
            "object": object(),
            "class": type(base),
        }[kind]
    raise TypeError(f"no hostile values for {type(base).__name__}")


def _hostile_array(x: np.ndarray, kind: str, where: int) -> Any:
    x = np.array(x, dtype=np.float64)
    flat = x.reshape(-1)
    k = where % max(flat.size, 1)

    def with_value(v: float) -> np.ndarray:
        y = x.copy().reshape(-1)
        if y.size:
            y[k] = v
        return y.reshape(x.shape)

    if kind == "drop_col":
        return x[..., :-1] if x.ndim and x.shape[-1] > 1 else x[:0]
    if kind == "add_axis":
        return x[None]
    if kind == "flatten":
        return flat.copy()
    if kind == "empty":
        return np.zeros((0, *x.shape[1:]))
    if kind == "one_row":
        return x[:1].copy() if x.ndim else x
    if kind == "empty_2d":
        return np.zeros((0, 0))
    if kind in ("nan", "inf", "neg_inf", "big", "neg_big", "tiny", "zero_elem", "max_elem", "subnormal_sq"):
        v = {
            "nan": math.nan,
            "inf": math.inf,
            "neg_inf": -math.inf,
            "big": 1e300,
            "neg_big": -1e300,
            "tiny": 1e-300,
            "zero_elem": 0.0,
            "max_elem": sys.float_info.max,
            # its square is subnormal: a norm computed plainly loses its digits
            "subnormal_sq": -1.7e-158,
        }[kind]
        return with_value(v)
    if kind == "max_all":
        # every value the largest double (sums and squares overflow), signs kept
        return np.where(x < 0, -sys.float_info.max, sys.float_info.max)
    if kind == "scale_big":
        return x * 1e300
    if kind == "scale_tiny":
        return x * 1e-300
    if kind == "zeros":
        return np.zeros_like(x)
    if kind == "float32":
        return x.astype(np.float32)
    if kind == "big_endian":
        return x.astype(">f8")
    if kind == "fortran":
        return np.asfortranarray(x)
    if kind == "strided":
        return np.repeat(x, 2, axis=0)[::2] if x.ndim else x
    if kind == "object":
        return x.astype(object)
    if kind == "complex":
        return x.astype(complex)
    if kind == "string":
        return x.astype(str)
    if kind == "int":
        return np.round(x).astype(np.int64)
    if kind == "bool":
        return x != 0
    if kind == "list":
        return x.tolist()
    if kind == "scalar":
        return float(flat[0]) if flat.size else 0.0
    if kind == "none":
        return None
    if kind == "drop_row":
        # a length that disagrees with the call's other arrays
        return x[:-1].copy() if x.ndim and len(x) > 1 else x
    if kind == "add_row":
        return np.concatenate([x, x[-1:]]) if x.ndim and len(x) else x
    if kind == "all_nan":
        return np.full_like(x, np.nan)
    if kind == "nan_row":
        y = x.copy()
        if y.ndim and len(y):
            y[k % len(y)] = np.nan
        return y
    if kind == "neg_zero":
        return with_value(-0.0)
    if kind == "read_only":
        y = x.copy()
        y.flags.writeable = False
        return y
    if kind == "float16":
        return x.astype(np.float16)
    if kind == "uint8":
        return np.clip(np.round(x), 0, 255).astype(np.uint8)
    if kind == "zero_d":
        return np.array(flat[0] if flat.size else 0.0)
    if kind == "trailing_axis":
        return x[..., None]
    raise ValueError(kind)


def mutations_for(base: Any) -> tuple[str, ...]:
    if isinstance(base, np.ndarray):
        return ARRAY_MUTATIONS
    if isinstance(base, (bool, np.bool_)):
        return BOOL_MUTATIONS
    if isinstance(base, str):
        return STRING_MUTATIONS
    if isinstance(base, (int, float, np.integer, np.floating)):
        return SCALAR_MUTATIONS
    if _imuflow_object(base):
        return OBJECT_MUTATIONS
    if base is None:
        return NONE_MUTATIONS
    return ()


# --------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------


def _arrays_in(x: Any, depth: int = 0) -> list[tuple[str, np.ndarray]]:
    """Every float array reachable from a result (tuples, lists, dicts, dataclasses, objects
    with ``__dict__``), with the attribute path that leads to it."""
    out: list[tuple[str, np.ndarray]] = []
    if depth > 4:
        return out
    if isinstance(x, np.ndarray):
        if x.dtype.kind == "f":
            out.append(("", x))
    elif isinstance(x, (float, np.floating)):
        out.append(("", np.asarray(x, dtype=np.float64)))
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x[:50]):
            out += [(f"[{i}]{p}", a) for p, a in _arrays_in(v, depth + 1)]
    elif isinstance(x, dict):
        for k, v in list(x.items())[:50]:
            out += [(f"[{k!r}]{p}", a) for p, a in _arrays_in(v, depth + 1)]
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        for f in dataclasses.fields(x):
            out += [(f".{f.name}{p}", a) for p, a in _arrays_in(getattr(x, f.name), depth + 1)]
    elif hasattr(x, "__dict__") and not isinstance(x, (type, types.ModuleType)):
        for k, v in list(vars(x).items())[:50]:
            if not k.startswith("__"):
                out += [(f".{k}{p}", a) for p, a in _arrays_in(v, depth + 1)]
    return out


def _finite_value(x: Any) -> bool:
    """Whether an argument holds no NaN or infinity (non-numeric arguments count as finite)."""
    try:
        a = np.asarray(x)
    except Exception:
        return True
    if a.dtype.kind in "fc":
        return bool(np.isfinite(a).all())
    if a.dtype == object:
        try:
            return bool(np.isfinite(a.astype(float)).all())
        except (TypeError, ValueError):
            return True
    return True


def _snapshot(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.copy()
    try:
        return copy.deepcopy(x)
    except Exception:
        return None


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.shape == b.shape
            and a.dtype == b.dtype
            and (np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
        )
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    return True


def verdict(spec: dict[str, Any], fixtures: Any, table: dict[str, Any]) -> dict[str, Any]:
    """Runs one (possibly mutated) call and reports on it."""
    from imuflow.errors import ImuflowError

    key = spec["key"]
    entry = table[key] if key in table else __import__("fuzz_table").HARNESS[key]
    fn, args, kwargs = entry.build(fixtures)
    names = list(entry.names(fn, args, kwargs))
    mutated = None
    if spec.get("arg") is not None:
        slot = spec["arg"]
        base = args[slot] if isinstance(slot, int) else kwargs[slot]
        value = hostile_value(base, spec["kind"], spec.get("where", 0))
        if isinstance(slot, int):
            args = [*args]
            args[slot] = value
            mutated = names[slot] if slot < len(names) else f"#{slot}"
        else:
            kwargs = {**kwargs, slot: value}
            mutated = slot
    inputs = list(args) + list(kwargs.values())
    before = [_snapshot(v) for v in inputs]
    finite_in = all(_finite_value(v) for v in inputs)
    out: dict[str, Any] = {"key": key, "arg": mutated, "kind": spec.get("kind"), "problems": []}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fn(*args, **kwargs)
    except ImuflowError as e:
        msg = str(e)
        out["raised"] = f"{type(e).__name__}: {msg}"
        allowed = set(names) | set(kwargs) | set(entry.extra_names)
        if not any(re.search(rf"(?<![A-Za-z0-9_]){re.escape(n)}(?![A-Za-z0-9_])", msg) for n in allowed):
            out["problems"].append(f"message names no argument of the call ({sorted(allowed)}): {msg}")
        if "internal error" in msg:
            out["problems"].append(f"internal error: {msg}")
        return out
    except Exception as e:
        out["raised"] = f"{type(e).__name__}: {e}"
        tb = traceback.format_exc().splitlines()[-6:]
        out["problems"].append(f"not an ImuflowError: {type(e).__name__}: {e} | {' / '.join(tb)}")
        return out
    for v, b in zip(inputs, before, strict=False):
        if not _same(b, v):
            out["problems"].append("an input was mutated")
    arrays = _arrays_in(res)
    if finite_in and key not in NAN_OK:
        for path, a in arrays:
            # `meta` records settings, where infinity means "off" (an unlimited bandwidth).
            if a.size and ".meta" not in path and not np.isfinite(a).all():
                out["problems"].append(f"non-finite output {path} from finite input")
                break
    if entry.quat_out is not None:
        for path, a in arrays:
            if re.fullmatch(entry.quat_out, path) and a.ndim >= 1 and a.shape[-1] == 4 and a.size:
                rows = a.reshape(-1, 4)
                rows = rows[np.isfinite(rows).all(axis=1)]
                n = np.linalg.norm(rows, axis=1)
                if rows.size and not np.all(np.abs(n - 1) < 1e-9):
                    out["problems"].append(
                        f"non-unit quaternion in {path}: norms {n[np.abs(n - 1) >= 1e-9][:3]}"
                    )
    out["returned"] = type(res).__name__
    return out


#: Calls whose documented result may be NaN for finite input (with the reason).
NAN_OK = {
    # NaN when no sample is scored (all masked out): documented.
    "metrics.heading_offset",
    "metrics.remove_heading_offset",
    "metrics.broad_errors",
    "metrics.scored_errors",
    "metrics.rmse",
    "metrics.statistic",
    "metrics.percentiles",
    "metrics.group_means",
    # The sensitivity matrix is NaN for one pair or an infinite weight (as scipy's).
    "rotation.align_vectors",
    # final_percent is NaN when the reference does not move (distance 0): documented.
    "position.summary",
    # NaN when the speed never exceeds the threshold fraction (no movement): documented.
    "kinematics.movement_time",
    "kinematics.reach_extent",  # NaN when every row is missing (documented)
}

#: Findings that are known and not fixed yet (regex on the report, with the reason). Each is a
#: failure of the contract, listed so that the suite stays green on everything else; the list
#: is printed by the tests. Shrink it.
KNOWN: dict[str, str] = {}


def serve(conn: Any) -> None:
    """The worker loop: specs in, verdicts out, until ``None``."""
    import os
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import fuzz_table as tbl

    import imuflow

    imuflow.set_num_threads(1)
    fixtures = tbl.Fixtures()
    answer(conn, lambda spec: verdict(spec, fixtures, tbl.TABLE))


def answer(conn: Any, verdict: Any) -> None:
    """Every worker's loop, once set up: says "ready", then a verdict for each spec until
    ``None`` (a failure of the harness itself is reported as a problem of that spec)."""
    conn.send("ready")
    while True:
        spec = conn.recv()
        if spec is None:
            return
        try:
            conn.send(verdict(spec))
        except Exception as e:
            problem = f"harness error: {type(e).__name__}: {e}"
            conn.send({"key": str(spec.get("key", spec)), "problems": [problem]})
