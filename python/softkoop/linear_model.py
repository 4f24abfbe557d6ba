"""The single hand-off between identification and control: a lifted linear model.

    z[k+1] = A z[k] + B u[k],    y[k] = C z[k]

in *scaled* coordinates: outputs and inputs are mapped to [-1, 1] by affine scalers fitted on
training data (docs/theory/koopman.md §1). Control code (DenseMPC, LQR) consumes a
LinearModel whatever produced it (EDMD, DeepKoopman, online RLS); it converts references,
bounds and measurements with the model's scalers and lifts measured histories with
``model.lift``. LinearModel implements the model protocol
(:mod:`softkoop.model_protocol`): ``lift``, ``step``, ``output``, ``output_jacobian``,
``simulate``, ``simulate_batch`` and ``linearize``.

Rollouts (``simulate``, ``simulate_batch``) run in C++ (softkoop._core.koopman.LinearRollout).
``save``/``load`` use one ``.npz`` file holding A, B, C, both scalers, ``n_delays``, ``info``
and, for an EDMD model, the dictionary spec, so a loaded model lifts histories exactly as the
one that was saved.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from softkoop._validation import as_array

__all__ = ["AffineScaler", "DictionaryLift", "LinearModel"]


@dataclass(frozen=True)
class AffineScaler:
    """x_scaled = (x - centre) / half_range, channel-wise.

    ``fit`` maps the data range of each channel to [-1, 1]; a constant channel gets
    half_range 1 (kept, not dropped) and is flagged in ``constant``.
    """

    centre: np.ndarray
    half_range: np.ndarray
    constant: np.ndarray = field(default=None, compare=False)  # bool mask, set by fit

    def __post_init__(self):
        if self.constant is None:
            object.__setattr__(self, "constant", np.zeros(np.shape(self.centre), dtype=bool))

    @classmethod
    def identity(cls, n: int) -> "AffineScaler":
        return cls(np.zeros(n), np.ones(n))

    @classmethod
    def fit(cls, data, name: str = "data") -> "AffineScaler":
        x = as_array(data, name, ndim=2)
        if x.shape[0] == 0:
            raise ValueError(f"{name}: cannot fit a scaler on zero samples")
        lo, hi = x.min(axis=0), x.max(axis=0)
        half = (hi - lo) / 2.0
        const = ~(half > 1e-12 * np.maximum(1.0, np.abs(hi)))
        half = np.where(const, 1.0, half)
        return cls((hi + lo) / 2.0, half, const)

    @property
    def size(self) -> int:
        return int(self.centre.shape[0])

    def transform(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.centre) / self.half_range

    def inverse_transform(self, x) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) * self.half_range + self.centre

    def transform_delta(self, dx) -> np.ndarray:
        """Scale a difference (no offset), e.g. a Δu bound."""
        return np.asarray(dx, dtype=np.float64) / self.half_range


class DictionaryLift:
    """The EDMD lift ``psi(zeta)`` as a serialisable callable (see koopman/dictionary.hpp).

    ``zeta = [y_k, y_{k-1}, ..., y_{k-d}, u_{k-1}, ..., u_{k-d}]`` (Bruder ordering) and
    ``psi = [zeta; monomials of degree 2..P; RBFs; 1]``, all in scaled coordinates.

    Parameters
    ----------
    n_outputs, n_inputs, delays, degree : int
    rbf : {"none", "thin_plate", "gaussian"}
    rbf_centres : (n_rbf, n_zeta) array, optional
    rbf_shape : float
        Gaussian shape (1 / length scale), unused for thin-plate splines.
    """

    def __init__(
        self,
        n_outputs: int,
        n_inputs: int,
        delays: int,
        degree: int = 1,
        rbf: str = "none",
        rbf_centres=None,
        rbf_shape: float = 1.0,
    ):
        from softkoop import _core

        centres = None if rbf_centres is None else as_array(rbf_centres, "rbf_centres", ndim=2)
        self.dictionary = _core.koopman.Dictionary(
            int(n_outputs),
            int(n_inputs),
            int(delays),
            int(degree),
            str(rbf),
            centres,
            float(rbf_shape),
        )

    @property
    def n_features(self) -> int:
        return int(self.dictionary.n_features)

    @property
    def delays(self) -> int:
        return int(self.dictionary.delays)

    def spec(self) -> dict:
        """Everything needed to rebuild this lift (stored by ``LinearModel.save``)."""
        d = self.dictionary
        return {
            "n_outputs": d.n_outputs,
            "n_inputs": d.n_inputs,
            "delays": d.delays,
            "degree": d.degree,
            "rbf": d.rbf,
            "rbf_centres": np.asarray(d.rbf_centres),
            "rbf_shape": d.rbf_shape,
        }

    @classmethod
    def from_spec(cls, spec: dict) -> "DictionaryLift":
        centres = spec.get("rbf_centres")
        if centres is not None and np.size(centres) == 0:
            centres = None
        return cls(
            spec["n_outputs"],
            spec["n_inputs"],
            spec["delays"],
            spec["degree"],
            spec["rbf"],
            centres,
            spec["rbf_shape"],
        )

    # Pickle through the spec: the compiled Dictionary is not picklable, and models are
    # shipped to Dask workers and saved by users with pickle/joblib.
    def __getstate__(self) -> dict:
        return self.spec()

    def __setstate__(self, spec: dict) -> None:
        self.dictionary = DictionaryLift.from_spec(spec).dictionary

    def __call__(self, y_hist, u_hist) -> np.ndarray:
        """psi from *scaled* histories y_hist (d+1, p), u_hist (d, m), oldest first -> (N,)."""
        y = np.ascontiguousarray(y_hist, dtype=np.float64)
        u = np.ascontiguousarray(
            np.reshape(u_hist, (self.delays, self.dictionary.n_inputs)), dtype=np.float64
        )
        zeta = self.dictionary.delay_state(y, u)
        return self.dictionary.lift(np.ascontiguousarray(zeta[None, :]))[0]

    def lift_trajectory(self, Y, U) -> np.ndarray:
        """psi(zeta_k) for k = d .. T-1 of one scaled trajectory Y (T, p), U (T, m) -> (T-d, N)."""
        return self.dictionary.lift_trajectory(
            np.ascontiguousarray(Y, dtype=np.float64), np.ascontiguousarray(U, dtype=np.float64)
        )

    def __repr__(self) -> str:
        d = self.dictionary
        return (
            f"DictionaryLift(p={d.n_outputs}, m={d.n_inputs}, delays={d.delays}, "
            f"degree={d.degree}, rbf={d.rbf!r}, N={d.n_features})"
        )


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True, order="C")
    a.setflags(write=False)
    return a


class _ModelMatrix:
    """A, B or C of a LinearModel: stored frozen (read-only) as ``_<name>``; assigning a new
    matrix validates it and drops the cached C++ rollout built from the old one."""

    def __set_name__(self, owner, name):
        self.name, self.attr = name, "_" + name

    def __get__(self, obj, owner=None):
        return self if obj is None else getattr(obj, self.attr)

    def __set__(self, obj, value):
        setattr(obj, self.attr, _frozen(as_array(value, self.name, ndim=2)))
        obj._rollout = None


class _LiftSlot:
    """``model.lift``: reading gives the protocol method (physical histories, see
    :meth:`LinearModel.lift_history`); assigning a callable sets the scaled-history lifter
    (``model.lifter``), as the ``lift=`` constructor argument does."""

    def __get__(self, obj, owner=None):
        return self if obj is None else obj.lift_history

    def __set__(self, obj, value):
        obj.lifter = value


class LinearModel:
    """z+ = A z + B u, y = C z (scaled coordinates), with scalers and a lift.

    A, B, C are stored as read-only copies so that the cached C++ rollout cannot go stale.
    The callable passed as ``lift`` is kept as ``lifter``; the method ``model.lift(y_hist,
    u_hist)`` is the model protocol's lift on *physical* histories (the same as
    :meth:`lift_history`).

    Parameters
    ----------
    A : (N, N), B : (N, m), C : (p, N)
    y_scaler, u_scaler : AffineScaler, optional (identity if omitted)
    lift : callable ``lift(y_hist, u_hist) -> z`` on *scaled* histories, optional
        ``y_hist`` is (n_delays + 1, p) oldest first, ``u_hist`` is (n_delays, m) oldest
        first. The identifier that made the model provides it (EDMD: a
        :class:`DictionaryLift`; deep: encoder). Without one, the model can only be simulated
        from a given z0.
    n_delays : int
        Number of past samples the lift needs (0 for a static lift).
    info : dict, optional
        Free-form provenance (fit statistics); saved as JSON.
    """

    def __init__(
        self,
        A,
        B,
        C,
        *,
        y_scaler=None,
        u_scaler=None,
        lift=None,
        n_delays: int = 0,
        info: dict | None = None,
    ):
        A = as_array(A, "A", ndim=2)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError(f"A: expected a square matrix, got shape {A.shape}")
        B = as_array(B, "B", ndim=2)
        if B.shape[0] != n:
            raise ValueError(f"B: expected {n} rows to match A {A.shape}, got shape {B.shape}")
        C = as_array(C, "C", ndim=2)
        if C.shape[1] != n:
            raise ValueError(f"C: expected {n} columns to match A {A.shape}, got shape {C.shape}")
        self._rollout = None  # C++ LinearRollout, built on first use
        self._A, self._B, self._C = _frozen(A), _frozen(B), _frozen(C)
        self.y_scaler = y_scaler or AffineScaler.identity(self.C.shape[0])
        self.u_scaler = u_scaler or AffineScaler.identity(self.B.shape[1])
        if self.y_scaler.size != self.n_outputs:
            raise ValueError(f"y_scaler: size {self.y_scaler.size} != n_outputs {self.n_outputs}")
        if self.u_scaler.size != self.n_inputs:
            raise ValueError(f"u_scaler: size {self.u_scaler.size} != n_inputs {self.n_inputs}")
        self.lifter = lift
        self.n_delays = int(n_delays)
        if self.n_delays < 0:
            raise ValueError(f"n_delays: must be >= 0, got {n_delays}")
        if isinstance(lift, DictionaryLift) and lift.delays != self.n_delays:
            raise ValueError(f"n_delays: {n_delays} does not match the lift's delays {lift.delays}")
        self.info = dict(info or {})

    @property
    def n_state(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def __getstate__(self) -> dict:
        # The cached C++ rollout is rebuilt on demand after unpickling.
        state = dict(self.__dict__)
        state["_rollout"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        for k in ("A", "B", "C"):  # pickles written before A, B, C became properties
            if k in state:
                state["_" + k] = state.pop(k)
        state.pop("_rollout_key", None)
        if "lift" in state:  # pickles written before the lifter was renamed
            state["lifter"] = state.pop("lift")
        state["_rollout"] = None
        self.__dict__.update(state)

    # A, B, C are read-only arrays; assigning a new one drops the cached C++ rollout.
    A = _ModelMatrix()
    B = _ModelMatrix()
    C = _ModelMatrix()
    lift = _LiftSlot()

    def _core_rollout(self):
        r = self._rollout
        if r is None:
            from softkoop import _core

            r = self._rollout = _core.koopman.LinearRollout(self._A, self._B, self._C)
        return r

    # -- lifting -------------------------------------------------------------------------
    def lift_history(self, y_hist, u_hist) -> np.ndarray:
        """Lifted state from *physical* histories (scales them, then calls ``lift``).

        Parameters
        ----------
        y_hist : (n_delays + 1, p) outputs, oldest first (the last row is the current y_k)
        u_hist : (n_delays, m) inputs, oldest first (the last row is u_{k-1})

        Returns
        -------
        z : (N,) scaled lifted state
        """
        if self.lifter is None:
            raise ValueError("this LinearModel has no lift; pass z0 directly")
        y = as_array(y_hist, "y_hist", shape=(self.n_delays + 1, self.n_outputs))
        if np.size(u_hist) == 0 and self.n_delays * self.n_inputs == 0:
            u_hist = np.zeros((self.n_delays, self.n_inputs))  # nothing to pass: any empty form
        u = as_array(u_hist, "u_hist", shape=(self.n_delays, self.n_inputs))
        return np.asarray(
            self.lifter(self.y_scaler.transform(y), self.u_scaler.transform(u)), dtype=np.float64
        )

    def lift_trajectory(self, Y, U) -> np.ndarray:
        """Lifted states z_k, k = n_delays .. T-1, of a *physical* trajectory -> (T - d, N).

        Y (T, p) and U (T, m) hold y_k and u_k at the same instant. Needs a lift with a
        ``lift_trajectory`` method on scaled data (an EDMD DictionaryLift, a POD lift).
        """
        if not hasattr(self.lifter, "lift_trajectory"):
            raise ValueError(
                "lift_trajectory needs a lift with lift_trajectory (an EDMD DictionaryLift); "
                "use lift_history"
            )
        y = as_array(Y, "Y", ndim=2, shape=(None, self.n_outputs))
        u = as_array(U, "U", ndim=2, shape=(y.shape[0], self.n_inputs))
        return self.lifter.lift_trajectory(self.y_scaler.transform(y), self.u_scaler.transform(u))

    # -- rollouts ------------------------------------------------------------------------
    def simulate(self, z0, U) -> np.ndarray:
        """Roll the model out from z0 under scaled inputs U (T, m); returns scaled Y (T+1, p).

        Row 0 is C z0; row k is C z_k after k steps. Runs in C++ (the GIL is released for
        long rollouts). C-contiguous float64 arrays go straight to C++, which checks their
        shapes and finiteness (ValueError); anything else is converted first.
        """
        rollout = self._rollout or self._core_rollout()
        y = rollout.simulate_ready(z0, U)
        if y is not None:
            return y
        z = np.ascontiguousarray(as_array(z0, "z0"))
        u = np.ascontiguousarray(as_array(U, "U"))
        if z.shape != (self.n_state,):
            raise ValueError(f"z0: expected shape ({self.n_state},), got {z.shape}")
        if u.ndim != 2 or u.shape[1] != self.n_inputs:
            raise ValueError(f"U: expected shape (T, {self.n_inputs}), got {u.shape}")
        return rollout.simulate(z, u)

    def step(self, z, u) -> np.ndarray:
        """One step of the lifted model: ``A z + B u`` (scaled coordinates) -> (N,).

        The lean call for step-by-step use; ``C @ z`` (or ``z[:p]`` for an EDMD model) is the
        output. Checks as in :meth:`simulate`.
        """
        rollout = self._rollout or self._core_rollout()
        zn = rollout.step_ready(z, u)
        if zn is not None:
            return zn
        zz = np.ascontiguousarray(as_array(z, "z", shape=(self.n_state,)))
        uu = np.ascontiguousarray(as_array(u, "u", shape=(self.n_inputs,)))
        return rollout.step_ready(zz, uu)

    def output(self, z) -> np.ndarray:
        """Scaled output ``C z`` (p,) of a lifted state z (N,)."""
        return self._C @ as_array(z, "z", shape=(self.n_state,))

    def output_jacobian(self, z=None) -> np.ndarray:
        """d output / d z = C (p, N); ``z`` (N,) is accepted for the protocol and checked."""
        if z is not None:
            as_array(z, "z", shape=(self.n_state,))
        return self._C.copy()

    def linearize(self, z_traj, u_traj):
        """The protocol's affine model along (z_traj (T+1, N), u_traj (T, m)).

        Exact for a linear model: A_k = A, B_k = B, c_k = 0, C_k = C, y0_k = 0.
        Returns a :class:`softkoop.model_protocol.Linearization`.
        """
        from softkoop.model_protocol import Linearization, check_linearize_args

        z, u = check_linearize_args(self, z_traj, u_traj)
        T = u.shape[0]
        N, m, p = self.n_state, self.n_inputs, self.n_outputs
        return Linearization(
            np.broadcast_to(self._A, (T, N, N)).copy(),
            np.broadcast_to(self._B, (T, N, m)).copy(),
            np.zeros((T, N)),
            np.broadcast_to(self._C, (T + 1, p, N)).copy(),
            np.zeros((T + 1, p)),
        )

    def simulate_batch(self, Z0, U, *, threads: int = 1) -> np.ndarray:
        """Batched rollouts: Z0 (B, N) and scaled U (B, T, m) -> scaled Y (B, T+1, p).

        ``threads`` > 1 splits the batch over threads (identical results for any count).
        """
        z = as_array(Z0, "Z0", ndim=2, shape=(None, self.n_state))
        u = as_array(U, "U", ndim=3)
        if u.shape[0] != z.shape[0] or u.shape[2] != self.n_inputs:
            raise ValueError(
                f"U: expected shape ({z.shape[0]}, T, {self.n_inputs}) to match "
                f"Z0 {z.shape}, got {u.shape}"
            )
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads: expected an integer, got {type(threads).__name__}")
        return self._core_rollout().simulate_batch(z, u, int(threads))

    def predict(self, y_hist, u_hist, U) -> np.ndarray:
        """Physical rollout from physical histories: outputs (T+1, p) in physical units.

        Parameters
        ----------
        y_hist : (n_delays + 1, p), u_hist : (n_delays, m) physical histories, oldest first
        U : (T, m) physical future inputs u_k, u_{k+1}, ...

        Returns
        -------
        Y : (T + 1, p); row 0 reproduces C z_k (= y_k for an EDMD model).
        """
        z0 = self.lift_history(y_hist, u_hist)
        u = as_array(U, "U", ndim=2, shape=(None, self.n_inputs))
        return self.y_scaler.inverse_transform(self.simulate(z0, self.u_scaler.transform(u)))

    # -- persistence ---------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the model to ``path`` (.npz path or binary file object): matrices, scalers,
        n_delays, info, lift spec.

        Only a :class:`DictionaryLift` (or no lift) can be stored; another callable raises
        ValueError (save its parameters with the identifier that owns it).
        """
        np.savez(_npz_target(path), **model_arrays(self, "softkoop.LinearModel/1"))

    @classmethod
    def load(cls, path) -> "LinearModel":
        """Read a model written by :meth:`save` (a path or a binary file object)."""
        with np.load(_npz_target(path), allow_pickle=False) as f:
            kw = read_model_arrays(f, "softkoop.LinearModel/", path)
            return cls(kw.pop("A"), kw.pop("B"), kw.pop("C"), **kw)

    def __repr__(self) -> str:
        return (
            f"LinearModel(n_state={self.n_state}, n_inputs={self.n_inputs}, "
            f"n_outputs={self.n_outputs}, n_delays={self.n_delays})"
        )


def _npz_target(path):
    """A path for np.savez/np.load, or a file object passed through."""
    return path if hasattr(path, "read") or hasattr(path, "write") else os.fspath(path)


def model_arrays(model: "LinearModel", fmt: str) -> dict:
    """The .npz arrays of a LinearModel (or of the linear part of another form): A, B, C,
    scalers, n_delays, info and the lift spec, tagged with the format string ``fmt``."""
    arrays = {
        "format": np.array(fmt),
        "A": model.A,
        "B": model.B,
        "C": model.C,
        "y_centre": model.y_scaler.centre,
        "y_half_range": model.y_scaler.half_range,
        "y_constant": model.y_scaler.constant,
        "u_centre": model.u_scaler.centre,
        "u_half_range": model.u_scaler.half_range,
        "u_constant": model.u_scaler.constant,
        "n_delays": np.array(model.n_delays),
        "info": np.array(json.dumps(model.info, default=_json_default)),
    }
    if model.lifter is None:
        arrays["lift_kind"] = np.array("none")
    elif isinstance(model.lifter, DictionaryLift):
        spec = model.lifter.spec()
        arrays["lift_kind"] = np.array("dictionary")
        arrays["lift_spec"] = np.array(
            json.dumps({k: v for k, v in spec.items() if k != "rbf_centres"})
        )
        arrays["lift_rbf_centres"] = np.asarray(spec["rbf_centres"], dtype=np.float64)
    else:
        # a lift that knows why it cannot be stored says so (e.g. the PODLift)
        why = getattr(model.lifter, "not_serialisable", None)
        if why:
            raise ValueError(f"save: {why}")
        raise ValueError(
            "save: the lift is a plain callable and cannot be stored; only an "
            "EDMD DictionaryLift (or lift=None) is serialisable"
        )
    return arrays


def read_model_arrays(f, fmt_prefix: str, path) -> dict:
    """Inverse of :func:`model_arrays`: keyword arguments A, B, C, y_scaler, u_scaler, lift,
    n_delays, info from an open .npz whose format starts with ``fmt_prefix``."""
    if "format" not in f or not str(f["format"]).startswith(fmt_prefix):
        raise ValueError(f"{path}: not a {fmt_prefix.rstrip('/').replace('.', ' ')} file")
    ys = AffineScaler(f["y_centre"], f["y_half_range"], f["y_constant"].astype(bool))
    us = AffineScaler(f["u_centre"], f["u_half_range"], f["u_constant"].astype(bool))
    lift = None
    if str(f["lift_kind"]) == "dictionary":
        spec = json.loads(str(f["lift_spec"]))
        spec["rbf_centres"] = f["lift_rbf_centres"]
        lift = DictionaryLift.from_spec(spec)
    return {
        "A": f["A"],
        "B": f["B"],
        "C": f["C"],
        "y_scaler": ys,
        "u_scaler": us,
        "lift": lift,
        "n_delays": int(f["n_delays"]),
        "info": json.loads(str(f["info"])),
    }


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"info: value of type {type(o).__name__} is not JSON-serialisable")
