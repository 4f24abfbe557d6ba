"""The kernels' instruction set: one CPU detection and one environment cap (SOFTKOOP_ISA, with
the deprecated per-family aliases SOFTKOOP_ROD_ISA and SOFTKOOP_DEEP_ISA), reported by
softkoop._core.isa(family). The caps are read once per process, so each setting runs in its own
interpreter."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import softkoop
from softkoop import _core

FAMILIES = ("rod", "deep", "gram", "rollout")
ORDER = ("baseline", "avx2", "avx512")

REPORT = r"""
import json
from softkoop import _core
print(json.dumps({
    "cpu": _core.cpu_isa(),
    "families": {f: _core.isa(f) for f in ("rod", "deep", "gram", "rollout")},
    "rollout_kernel": _core.koopman.LinearRollout.kernel_isa(),
    "deep_kernel": _core.deep.kernel_isa("float64"),
}))
"""


def _env(**caps: str) -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("SOFTKOOP_") or not k.endswith("ISA")
    }
    env.update(caps)
    # the child imports the very package under test
    env["PYTHONPATH"] = (
        os.path.dirname(os.path.dirname(softkoop.__file__)) + os.pathsep + env.get("PYTHONPATH", "")
    )
    return env


def report(**caps: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", REPORT],
        env=_env(**caps),
        check=True,
        timeout=120,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)


def capped(cpu: str, cap: str) -> str:
    return ORDER[min(ORDER.index(cpu), ORDER.index(cap))]


def test_queries_in_this_process():
    cpu = _core.cpu_isa()
    assert cpu in ORDER
    for f in FAMILIES:
        assert ORDER.index(_core.isa(f)) <= ORDER.index(cpu)
    assert _core.isa() == _core.isa("rollout")
    with pytest.raises(ValueError, match="family"):
        _core.isa("gpu")


def test_no_cap_runs_the_cpus_isa_everywhere():
    r = report()
    assert r["families"] == {f: r["cpu"] for f in FAMILIES}
    assert r["rollout_kernel"] == r["cpu"]
    assert r["deep_kernel"] == r["cpu"]


@pytest.mark.parametrize("cap", ["baseline", "sse2", "avx2"])
def test_softkoop_isa_caps_every_family(cap):
    r = report(SOFTKOOP_ISA=cap)
    want = capped(r["cpu"], "baseline" if cap == "sse2" else cap)
    assert r["families"] == {f: want for f in FAMILIES}
    assert r["rollout_kernel"] == want
    assert r["deep_kernel"] == want


def test_family_aliases_cap_their_family_only():
    r = report(SOFTKOOP_ROD_ISA="scalar")
    assert r["families"]["rod"] == "baseline"
    assert r["families"]["deep"] == r["families"]["gram"] == r["cpu"]
    r = report(SOFTKOOP_DEEP_ISA="generic")
    assert r["families"]["deep"] == r["deep_kernel"] == "baseline"
    assert r["families"]["rod"] == r["families"]["rollout"] == r["cpu"]


def test_the_lower_of_two_caps_wins():
    r = report(SOFTKOOP_ISA="avx2", SOFTKOOP_DEEP_ISA="generic", SOFTKOOP_ROD_ISA="avx512")
    assert r["families"]["deep"] == "baseline"
    assert r["families"]["rod"] == r["families"]["gram"] == capped(r["cpu"], "avx2")


@pytest.mark.parametrize("var", ["SOFTKOOP_ISA", "SOFTKOOP_ROD_ISA", "SOFTKOOP_DEEP_ISA"])
def test_an_unknown_value_fails_the_import_with_its_name(var):
    out = subprocess.run(
        [sys.executable, "-c", "import softkoop"],
        env=_env(**{var: "avx3"}),
        timeout=120,
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0
    assert var in out.stderr and "avx3" in out.stderr
    assert "baseline, avx2, avx512 or auto" in out.stderr
