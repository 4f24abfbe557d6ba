"""The C++ network behind a :class:`~softkoop.deep.DeepKoopman`: its construction from a
model config, and the checks of the architecture arguments."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from softkoop import _core
from softkoop._validation import positive_int

ACTIVATIONS = ("tanh", "elu", "relu", "identity", "linear")
DYNAMICS = ("linear", "bilinear")
DTYPES = {"float64": ("64", np.float64), "float32": ("32", np.float32)}


def layer_widths(x, name: str) -> list[int]:
    if isinstance(x, (str, bytes)) or not isinstance(x, Sequence) or len(x) == 0:
        raise ValueError(f"{name}: expected a non-empty list of layer widths, got {x!r}")
    return [positive_int(w, f"{name}[{i}]") for i, w in enumerate(x)]


def make_network(config: dict, p: int, m: int, threads: int, n_decoded: int = 0):
    suffix, _ = DTYPES[config["dtype"]]
    cls = getattr(_core.deep, "Network" + suffix)
    bilinear = config.get("dynamics", "linear") == "bilinear"
    kinematic = config.get("kinematic")
    if config.get("state_inclusive", False) or bilinear or kinematic:
        head = None
        if kinematic:
            from softkoop.deep._kinematic import make_decoder

            head = make_decoder(kinematic, p // (3 * kinematic["chains"]["n_points"]))
        return cls(
            p,
            m,
            list(config["encoder"]),
            list(config["decoder"]),
            config["activation"],
            config["lambda1"],
            config["lambda2"],
            config["weight_decay"],
            config["n_steps"],
            config["seed"],
            threads,
            bool(config.get("state_inclusive", False)),
            int(n_decoded),
            bilinear,
            head,
        )
    return cls(
        p,
        m,
        list(config["encoder"]),
        list(config["decoder"]),
        config["activation"],
        config["lambda1"],
        config["lambda2"],
        config["weight_decay"],
        config["n_steps"],
        config["seed"],
        threads,
    )
