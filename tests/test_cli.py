"""The command line: JSON output, human table, and one-line errors with non-zero exit."""

import json
import math
import os
import subprocess
import sys

import pytest

from rimless_jax.cli import main
from rimless_jax.poincare import exact_limit_cycle
from rimless_jax.model import WheelParams


def test_cycle_json_reports_the_gait(capsys):
    assert main(["cycle", "--json", "--slope-deg", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("theta_dot", "multiplier", "period", "speed", "phi", "slope"):
        assert key in out
    p = WheelParams(slope=math.radians(1))
    ex = exact_limit_cycle(math.radians(18.26), p)
    assert abs(out["theta_dot"] - float(ex.theta_dot)) < 1e-9
    assert abs(out["multiplier"] - float(ex.multiplier)) < 1e-7
    assert out["phi"] == math.radians(18.26) and out["slope"] == math.radians(1)
    assert abs(out["speed"] * out["period"] - 2 * 0.26 * math.sin(math.pi / 10)) < 1e-12


def test_bad_input_is_one_line_on_stderr_and_nonzero(capsys):
    cases = [
        (["cycle", "--phi-deg", "5"], "no walking gait"),
        (["cycle", "--set", "l1=-1"], "l1 must be > 0"),
        (["cycle", "--set", "l3=1"], "unknown parameter 'l3'"),
        (["cycle", "--set", "l1"], "--set expects NAME=VALUE"),
        (["cycle", "--set", "=0.3"], "--set expects NAME=VALUE"),
        (["cycle", "--set", "l1=abc"], "--set l1"),
        (["cycle", "--set", "n_spokes=8.5"], "--set n_spokes"),
        (["cycle", "--slope-deg", "30"], "slope must satisfy"),
        (["cycle", "--phi-deg", "100"], "outside (slope, pi/2 + slope)"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_entry_point_exits_nonzero_without_traceback():
    r = subprocess.run(
        [sys.executable, "-m", "rimless_jax.cli", "cycle", "--set", "m1=0"], capture_output=True, text=True
    )
    assert r.returncode == 2
    assert "m1 must be > 0" in r.stderr and "Traceback" not in r.stderr


def _fresh_python(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return r.stdout.strip()


def test_building_the_parser_does_not_import_jax():
    # `rimless-jax --help` answers without loading the numerics (each command imports them in run)
    code = "import sys; from rimless_jax.cli import build_parser; build_parser(); print('jax' in sys.modules)"
    assert _fresh_python(code) == "False"


@pytest.mark.parametrize("first", ["jax", "rimless_jax"])
def test_float64_holds_whichever_is_imported_first(first):
    second = "rimless_jax" if first == "jax" else "jax"
    code = (f"import {first}; import {second}; import jax.numpy as jnp; "
            "print(jnp.zeros(()).dtype, (jnp.ones(3) / 3).dtype)")
    assert _fresh_python(code) == "float64 float64"


def test_one_json_encoder_strict_and_typed():
    """rimless_jax.results: statuses by name/value, NaN/inf → null, complex → [re, im],
    Modules → objects, ``_`` keys dropped; the output is strict JSON."""
    import json

    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    from rimless_jax.results import dumps, to_jsonable
    from rimless_jax.status import LevelStatus, Status

    class Rec(eqx.Module):
        y: jnp.ndarray
        status: int

    obj = {"a": float("nan"), "b": np.array([1.0, np.inf]), "c": Status.STALL, "d": LevelStatus.UNVERIFIED,
           "e": np.array([1 + 2j]), "_raw": object(), "f": Rec(jnp.arange(2.0), 3), "g": np.float32(0.5)}
    out = to_jsonable(obj)
    assert out == {"a": None, "b": [1.0, None], "c": "stall", "d": "unverified", "e": [[1.0, 2.0]],
                   "f": {"y": [0.0, 1.0], "status": 3}, "g": 0.5}
    assert json.loads(dumps(obj)) == out


def test_version_and_every_help_shows_its_defaults(capsys):
    import rimless_jax
    from rimless_jax.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"rimless-jax {rimless_jax.__version__}"
    for command in ("cycle", "simulate", "roa", "design", "manipulator", "optimal-torso", "reproduce"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "default" in capsys.readouterr().out, command
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    assert "(default 18.26" in capsys.readouterr().out.replace("\n", " ")  # one φ0 default everywhere


def test_quiet_silences_notes_and_notes_never_touch_stdout(capsys):
    from rimless_jax.cli import common, main

    common.set_quiet(False)
    common.note("wrote x.png")
    common.note("compiling ...", interactive_only=True)  # stderr is not a terminal under pytest
    got = capsys.readouterr()
    assert got.out == "" and got.err == "wrote x.png\n"
    assert main(["cycle", "--quiet", "--json"]) == 0
    got = capsys.readouterr()
    assert got.err == "" and json.loads(got.out)["theta_dot"] < 0
    common.note("wrote y.png")
    assert capsys.readouterr().err == ""  # --quiet held for the rest of that command
    common.set_quiet(False)


@pytest.mark.parametrize("argv", [["cycle"], ["design", "--objective", "impact"]])
def test_every_number_in_a_json_output_has_its_unit(argv, capsys):
    """One rule (rimless_jax.results.UNITS, by key name): the "units" object of a --json output
    names the unit of every numeric key in it, and only of keys that are there (optimal-torso,
    roa, manipulator: checked in their own CLI tests)."""
    from json_units import assert_units_cover

    from rimless_jax.cli import main

    assert main([*argv, "--json", "--quiet"]) == 0
    assert_units_cover(json.loads(capsys.readouterr().out))


def test_every_numeric_field_of_the_json_results_has_a_unit():
    """The CT part of ``roa`` and ``simulate`` compile for minutes: their typed results' numeric
    fields (by annotation) are checked against the unit table instead."""
    import dataclasses

    from rimless_jax.analysis import study
    from rimless_jax.control.closed_loop import ClosedLoopSummary
    from rimless_jax.gait.summary import NominalGaitSummary
    from rimless_jax.results import UNITS

    kinds = (study.DTSummary, study.CTSummary, study.OpenLoopSummary, study.FullModelIntervals,
             study.StudySummary, ClosedLoopSummary, NominalGaitSummary)
    numeric = lambda ann: any(t in str(ann) for t in ("float", "int", "Intervals")) and "bool" not in str(ann)
    missing = {f"{k.__name__}.{f.name}" for k in kinds for f in dataclasses.fields(k)
               if numeric(f.type) and f.name not in UNITS}
    assert not missing, sorted(missing)
