"""Saving and loading a :class:`~softkoop.deep.DeepKoopman` as an ``.npz`` file (format
``softkoop.DeepKoopman/1``; the same file is the training checkpoint)."""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np

from softkoop.linear_model import AffineScaler

FORMAT = "softkoop.DeepKoopman/1"


def atomic_savez(path: str, **arrays) -> None:
    """Write an npz so that an existing file is replaced only by a complete new one."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


class Persistence:
    """Saving and loading a :class:`~softkoop.deep.DeepKoopman` (weights, Adam state, scalers,
    output maps, history) as an ``.npz`` file. Mixed into ``DeepKoopman``."""

    def _state(self) -> dict:
        net = self._require_built()
        m, v, step = net.get_adam()
        return {
            "format": np.array(FORMAT),
            "config": np.array(json.dumps(self.config)),
            "history": np.array(json.dumps(self.history_)),
            "shape": np.array([self.n_outputs, self.n_inputs], dtype=np.int64),
            "theta": net.get_parameters(),
            "adam_m": m,
            "adam_v": v,
            "adam_step": np.array(step, dtype=np.int64),
            "epochs_done": np.array(net.epochs_done, dtype=np.int64),
            "y_centre": self.y_scaler.centre,
            "y_half_range": self.y_scaler.half_range,
            "u_centre": self.u_scaler.centre,
            "u_half_range": self.u_scaler.half_range,
            "C": self.C_ if self.C_ is not None else np.zeros((0, 0)),
            "state_A": self.state_map_[0] if self.state_map_ is not None else np.zeros((0, 0)),
            "state_B": self.state_map_[1] if self.state_map_ is not None else np.zeros((0, 0)),
        }

    def save(self, path) -> None:
        """Save weights, optimiser state, scalers, output maps and history to an ``.npz`` file."""
        atomic_savez(os.fspath(path), **self._state())

    def __getstate__(self) -> dict:
        # The C++ network (and its worker threads) is not picklable: it travels as the
        # arrays of its .npz state and is rebuilt on unpickling.
        state = {k: v for k, v in self.__dict__.items() if k != "_net"}
        state["_net_state"] = self._state() if self._net is not None else None
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        arrays = state.pop("_net_state", None)
        self.__dict__.update(state)
        self._net = None
        if arrays is not None:
            config, self.config = self.config, {}
            self._apply_state(arrays, "pickle")
            self.config = config

    def _load_state(self, path) -> None:
        with np.load(os.fspath(path), allow_pickle=False) as f:
            self._apply_state(f, path)

    def _apply_state(self, f, path) -> None:
        """Set the model from the arrays of its saved state (an open .npz or a dict)."""
        if str(f["format"]) != FORMAT:
            raise ValueError(f"{path}: not a DeepKoopman file (format {str(f['format'])!r})")
        config = json.loads(str(f["config"]))
        for key in (
            "encoder",
            "decoder",
            "activation",
            "dtype",
            "n_steps",
            "n_delays",
            "state_inclusive",
        ):
            if key in self.config and config.get(key) != self.config[key]:
                raise ValueError(
                    f"{path}: checkpoint {key} = {config[key]!r} differs from this model's "
                    f"{self.config[key]!r}"
                )
        # Absent from the config of a linear model (its files are unchanged), so compared with
        # its default: a linear model must not resume a bilinear checkpoint or the reverse.
        if self.config and config.get("dynamics", "linear") != self.config.get(
            "dynamics", "linear"
        ):
            raise ValueError(
                f"{path}: checkpoint dynamics = {config.get('dynamics', 'linear')!r} differs "
                f"from this model's {self.config.get('dynamics', 'linear')!r}"
            )
        if self.config:  # resuming: the optimisation settings of this object win
            config.update({k: v for k, v in self.config.items() if k not in ("seed",)})
        self.config = config
        p, m = (int(x) for x in f["shape"])
        self.y_scaler = AffineScaler(np.array(f["y_centre"]), np.array(f["y_half_range"]))
        self.u_scaler = AffineScaler(np.array(f["u_centre"]), np.array(f["u_half_range"]))
        self._net = None
        self.build(p, m)
        self._net.set_parameters(np.array(f["theta"]))
        self._net.set_adam(np.array(f["adam_m"]), np.array(f["adam_v"]), int(f["adam_step"]))
        self._net.epochs_done = int(f["epochs_done"])
        C = np.array(f["C"])
        self.C_ = C if C.size else None
        self.state_map_ = None
        if "state_A" in f and f["state_A"].size:
            self.state_map_ = (np.array(f["state_A"]), np.array(f["state_B"]))
        self.history_ = json.loads(str(f["history"]))

    @classmethod
    def load(cls, path, threads: int = 1) -> "DeepKoopman":
        """Rebuild a model saved with :meth:`save` (or a training checkpoint)."""
        model = cls.__new__(cls)
        model.config = {}
        model.threads = int(threads)
        model._net = None
        model.y_scaler = model.u_scaler = None
        model.C_ = None
        model.state_map_ = None
        model.history_ = []
        model.best_ = model.initial_validation_ = model.warm_start_info_ = None
        model._load_state(path)
        return model
