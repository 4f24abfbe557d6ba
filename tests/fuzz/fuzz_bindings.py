"""Seeded fuzzing of every ``softkoop._core`` entry point (run as a script by test_bindings_fuzz.py).

Entry points are enumerated by introspection (functions, constructors, methods and property
setters of every submodule), so new bindings are covered without editing this file. Arguments
are drawn from pybind11's signature lines: arrays of assorted shapes, dtypes, memory layouts
and NaN/inf contents where an array is expected, edge-case numbers, strings, sequences,
callables, None and objects returned by earlier calls, with a share of deliberately wrong types.

The only property checked is the contract at the boundary: every call returns or raises a
Python exception. Each case is printed (and flushed) before it runs, so when the process
dies (segfault, abort) the parent test shows the case that killed it.

Usage: python fuzz_bindings.py SEED SECONDS
"""

from __future__ import annotations

import re
import resource
import sys
import time
import types

import numpy as np

import softkoop._core as core

SIGNATURE = re.compile(r"^(?:\d+\. )?(\w+)\((.*)\) -> .*$", re.M)


def entry_points():
    """(qualified name, callable, is_method, owner class or None, signatures) for every binding."""
    out = []
    for modname in sorted(n for n in dir(core) if isinstance(getattr(core, n), types.ModuleType)):
        mod = getattr(core, modname)
        for name in sorted(dir(mod)):
            if name.startswith("_"):
                continue
            obj = getattr(mod, name)
            if isinstance(obj, type) and not issubclass(obj, BaseException):
                if getattr(obj, "__module__", "").startswith(
                    "softkoop._core"
                ) and "__members__" in dir(obj):
                    continue  # enums: no behaviour to fuzz beyond construction from an int
                out.append((f"{modname}.{name}", obj, False, None, _signatures(obj.__init__)))
                for attr, member in sorted(vars(obj).items()):
                    if attr.startswith("_") and attr not in (
                        "__call__",
                        "__getitem__",
                        "__len__",
                        "__copy__",
                    ):
                        continue
                    if isinstance(member, property):
                        if member.fset is not None:
                            out.append(
                                (
                                    f"{modname}.{name}.{attr}=",
                                    member.fset,
                                    True,
                                    obj,
                                    _signatures(member.fset),
                                )
                            )
                        continue
                    if callable(member) and not isinstance(member, type):
                        out.append(
                            (
                                f"{modname}.{name}.{attr}",
                                getattr(obj, attr),
                                True,
                                obj,
                                _signatures(member),
                            )
                        )
            elif callable(obj) and not isinstance(obj, type):
                out.append((f"{modname}.{name}", obj, False, None, _signatures(obj)))
    return out


def _split_params(text: str) -> list[str]:
    parts, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        parts.append(cur.strip())
    return parts


def _signatures(fn) -> list[list[tuple[str, str, bool]]]:
    """Each overload as [(name, type text, has default)], ``self`` and ``*`` dropped."""
    sigs = []
    for m in SIGNATURE.finditer(getattr(fn, "__doc__", None) or ""):
        params = []
        for p in _split_params(m.group(2)):
            if p in ("*", "/") or p.startswith("self"):
                continue
            name, _, rest = p.partition(":")
            typ, _, default = rest.partition("=")
            params.append((name.strip(), typ.strip(), bool(default.strip())))
        sigs.append(params)
    return sigs or [[]]


class Fuzzer:
    DIMS = (0, 1, 2, 3, 4, 7)
    DTYPES = (
        np.float64,
        np.float64,
        np.float64,
        np.float32,
        np.int64,
        np.bool_,
        np.complex128,
        object,
    )

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self.pool: dict[type, list] = {}
        self.dims: list[int] = []  # sizes returned by earlier calls (n_state, n_inputs, ...)

    # -- values ---------------------------------------------------------------------------
    def pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def size(self) -> int:
        if self.dims and self.rng.random() < 0.4:
            return int(self.pick(self.dims))
        return int(self.pick(self.DIMS))

    def array(self):
        r = self.rng
        ndim = int(self.pick((0, 1, 1, 2, 2, 2, 3)))
        shape = tuple(self.size() for _ in range(ndim))
        dtype = self.pick(self.DTYPES)
        a = r.standard_normal(shape)
        if a.size and r.random() < 0.25:
            a.flat[int(r.integers(a.size))] = self.pick((np.nan, np.inf, -np.inf, 1e308, 5e-324))
        if dtype is object:
            a = a.astype(object)
        elif dtype is np.bool_:
            a = a > 0
        else:
            with np.errstate(invalid="ignore", over="ignore"):
                a = a.astype(dtype)
        layout = r.random()
        if layout < 0.15 and a.ndim >= 1:
            a = np.repeat(a, 2, axis=0)[::2]  # strided view, same shape
        elif layout < 0.25 and a.ndim == 2:
            a = np.asfortranarray(a)
        elif layout < 0.3 and a.ndim >= 1:
            a = a.copy()
            a.setflags(write=False)
        return a

    def number(self, kind: str):
        if kind == "int":
            return int(self.pick((0, 1, 2, 3, -1, 5, self.size(), -(2**40))))
        return float(self.pick((0.0, 1.0, 0.5, -1.0, 1e-3, np.nan, np.inf, -np.inf, 1e300, 0.01)))

    def callable_(self):
        def ret_none(*a, **k):
            return None

        def ret_false(*a, **k):
            return False

        def boom(*a, **k):
            raise ValueError("fuzz callback")

        def ret_junk(*a, **k):
            return "junk"

        return self.pick((ret_none, ret_false, boom, ret_junk))

    def junk(self):
        return self.pick(
            (None, "x", 3, -1.5, [1, 2], {"a": 1}, object(), b"\x00", np.float64(np.nan))
        )

    def value(self, typ: str):
        r = self.rng
        if r.random() < 0.08:
            return self.junk()
        for cls, objs in self.pool.items():
            if cls.__name__ in typ.split(".")[-1] or re.search(rf"\b{cls.__name__}\b", typ):
                if objs and r.random() < 0.9:
                    return self.pick(objs)
        if "ndarray" in typ or "NDArray" in typ or "numpy" in typ:
            return self.array()
        if "Callable" in typ:
            return self.callable_()
        if "Sequence" in typ or typ.startswith("list"):
            n = int(self.pick((0, 1, 2, 3, 3)))
            inner = "bool" if "bool" in typ else "float" if "Float" in typ else "int"
            return [self.value(inner) for _ in range(n)]
        if "Float" in typ or typ == "float":
            return self.number("float")
        if "Int" in typ or typ == "int":
            return self.number("int")
        if typ == "bool":
            return bool(r.random() < 0.5)
        if typ == "str":
            return self.pick(
                (
                    "",
                    "x",
                    "llt",
                    "ldlt",
                    "PositionVerlet",
                    "PEFRL",
                    "tanh",
                    "relu",
                    "float64",
                    "float32",
                    "damping_constant",
                    "uniform",
                    "physical",
                    "normal",
                    "gaussian",
                )
            )
        if typ == "dict":
            return {}
        # typing.Any / object / unknown: anything
        return self.pick((None, self.array(), self.number("float"), self.callable_(), self.junk()))

    def remember(self, result) -> None:
        vals = result if isinstance(result, (tuple, list)) else (result,)
        for v in vals[:8]:
            t = type(v)
            if getattr(t, "__module__", "").startswith("softkoop._core"):
                objs = self.pool.setdefault(t, [])
                if len(objs) < 6:
                    objs.append(v)
            elif isinstance(v, int) and not isinstance(v, bool) and 0 < v <= 64:
                if len(self.dims) < 32:
                    self.dims.append(v)


def _show(v) -> str:
    if isinstance(v, np.ndarray):
        layout = "C" if v.flags.c_contiguous else "F" if v.flags.f_contiguous else "strided"
        ro = "" if v.flags.writeable else " read-only"
        bad = ""
        if v.dtype.kind in "fc" and v.size and not np.isfinite(v).all():
            bad = " non-finite"
        return f"array(shape={v.shape}, dtype={v.dtype}, {layout}{ro}{bad})"
    if callable(v) and getattr(v, "__name__", "") in ("ret_none", "ret_false", "boom", "ret_junk"):
        return f"<callback {v.__name__}>"
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def main(seed: int, seconds: float) -> int:
    fz = Fuzzer(seed)
    eps = entry_points()
    # Seed the object pool through the public library (valid systems reach the deep paths).
    try:
        import softkoop.rod as rod

        fz.remember(rod.soft_arm().system())
        fz.remember(rod.cantilever().system())
    except Exception as exc:  # the fuzz itself still runs without them
        print(f"seed objects unavailable: {exc!r}", flush=True)
    calls = {name: 0 for name, *_ in eps}
    outcomes = {"ok": 0, "raised": 0}
    t_end = time.perf_counter() + seconds
    case = 0
    rounds = 0
    while True:  # one round calls every entry point once; rounds repeat until the time is up
        rounds += 1
        for name, fn, is_method, owner, sigs in eps:
            params = sigs[int(fz.rng.integers(len(sigs)))]
            # Drop some trailing defaulted parameters, sometimes pass one too many or too few.
            n = len(params)
            while n and params[n - 1][2] and fz.rng.random() < 0.5:
                n -= 1
            args = [fz.value(t) for _, t, _ in params[:n]]
            if fz.rng.random() < 0.05:
                args.append(fz.junk())
            elif args and fz.rng.random() < 0.05:
                args.pop()
            if is_method:
                objs = fz.pool.get(owner) or []
                self_obj = fz.pick(objs) if objs and fz.rng.random() < 0.95 else fz.junk()
                args = [self_obj, *args]
            case += 1
            print(f"case {case}: {name}({', '.join(_show(a) for a in args)})", flush=True)
            calls[name] += 1
            try:
                with np.errstate(all="ignore"):
                    res = fn(*args)
            except Exception:
                outcomes["raised"] += 1
                continue
            outcomes["ok"] += 1
            fz.remember(res)
        if time.perf_counter() > t_end:
            break
    never = sorted(k for k, v in calls.items() if v == 0)
    print(
        f"FUZZ-DONE cases={case} entry_points={len(eps)} rounds={rounds} ok={outcomes['ok']} "
        f"raised={outcomes['raised']} pool={sorted(t.__name__ for t in fz.pool)} never={never}",
        flush=True,
    )
    return 0


# A fuzzed size can ask for tens of GiB (e.g. a dictionary of a million features): under Linux
# overcommit that ends in the OOM killer, not in an exception. Capping the address space turns
# such a request into std::bad_alloc -> MemoryError, the exception a user gets on a machine with
# strict accounting (the same idea as libFuzzer's -rss_limit_mb).
ADDRESS_SPACE_LIMIT = 6 << 30

if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_LIMIT, resource.RLIM_INFINITY))
    sys.exit(main(int(sys.argv[1]), float(sys.argv[2])))
