"""Clear errors at the boundary: bad command-line values, absurd parameters, unwritable paths and
corrupt records are refused up front with one line naming the culprit (exit status 2), a bug is a
traceback plus one line (exit status 1). Everything here fails before any numerics."""

import json
import math
import os
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rimless_jax import RimlessError, cli
from rimless_jax.cli import cycle as cycle_cmd
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.experiments import reproduce as rep
from rimless_jax.model import WheelParams, check_torso_angle
from rimless_jax.simulate.policies import ConstantTorso, PDTorsoHold

ROOT = os.geteuid() == 0  # chmod does not stop root; those cases use a path under a file instead


def _refused(capsys, argv, *needles):
    """``main(argv)`` exits 2 with exactly one stderr line, no traceback, containing the needles."""
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


# --- 1. dynamics inputs -------------------------------------------------------------------------


@pytest.mark.parametrize("flag,value,needle", [
    ("--kp", "nan", "must be finite"), ("--kd", "inf", "must be finite"), ("--kp", "-1", "must be >= 0"),
    ("--u-max", "nan", "must be finite"), ("--u-max", "-2", "must be > 0"), ("--u-max", "0", "must be > 0"),
])
def test_simulate_refuses_bad_gains_naming_the_flag(capsys, flag, value, needle):
    _refused(capsys, ["simulate", flag, value], f"argument {flag}", needle)


@pytest.mark.parametrize("make,field", [
    (lambda v: PFLTorque(ConstantTorso(0.3), WheelParams(), kp=v), "PFLTorque.kp"),
    (lambda v: PFLTorque(ConstantTorso(0.3), WheelParams(), kd=v), "PFLTorque.kd"),
    (lambda v: PFLTorque(ConstantTorso(0.3), WheelParams(), u_max=v), "PFLTorque.u_max"),
    (lambda v: PDTorsoHold(phi_ref=0.3, kp=v), "PDTorsoHold.kp"),
    (lambda v: PDTorsoHold(phi_ref=0.3, kd=v), "PDTorsoHold.kd"),
])
def test_policies_refuse_bad_concrete_gains_and_keep_traced_ones_as_data(make, field):
    for v in (math.nan, -1.0, jnp.asarray(math.nan)):
        with pytest.raises(RimlessError, match=f"{field} must be "):
            make(v)
    if field != "PFLTorque.u_max":
        with pytest.raises(RimlessError, match=field):
            make(math.inf)
    else:
        make(math.inf)  # no saturation
    make(1.0)
    # traced: not checked (a NaN gain inside jit/vmap is data, status NONFINITE); tracing compiles nothing
    jax.make_jaxpr(lambda k: jnp.asarray(getattr(make(k), field.split(".")[1])))(jnp.asarray(math.nan))


# --- 2. absurd magnitudes; what main does with each kind of exception ---------------------------


@pytest.mark.parametrize("field,big,unit", [
    ("l1", 1.01e3, "[m]"), ("l2", 1.01e3, "[m]"), ("m1", 1.01e6, "[kg]"), ("m2", 1.01e6, "[kg]"),
    ("I1", 1.01e6, "[kg m^2]"), ("I2", 1.01e6, "[kg m^2]"), ("g", 1.01e3, "[m/s^2]"),
])
def test_wheel_params_have_upper_bounds_naming_field_range_and_unit(field, big, unit):
    bound = {"l": "1e3", "m": "1e6", "I": "1e6", "g": "1e3"}[field[0]]
    with pytest.raises(RimlessError, match=rf"{field} must be .*<= {bound} \[") as e:
        WheelParams(**{field: big})
    assert unit in str(e.value)
    WheelParams(**{field: float(bound)})  # the bound itself is allowed


@pytest.mark.parametrize("command", ["cycle", "optimal-torso", "simulate"])
def test_overflowing_parameter_is_one_line(capsys, command):
    _refused(capsys, [command, "--set", "g=1e300", "--json"], "g must be > 0 and <= 1e3 [m/s^2]")


def test_traced_check_is_one_line_and_a_bug_is_a_traceback(capsys, monkeypatch):
    traced = eqx.filter_jit(lambda g: WheelParams(g=g).g)  # the traced check of the new bound
    monkeypatch.setattr(cycle_cmd, "run", lambda args: traced(jnp.asarray(1e300)))
    err = _refused(capsys, ["cycle"], "rimless-jax cycle: error: WheelParams.g must be > 0 and <= 1e3 [m/s^2]")
    assert "EQX_ON_ERROR" not in err

    def bug(args):
        raise ZeroDivisionError("an internal slip")

    monkeypatch.setattr(cycle_cmd, "run", bug)
    assert cli.main(["cycle"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: an internal slip" in err
    assert err.rstrip("\n").splitlines()[-1] == cli.BUG_LINE

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cycle_cmd, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        cli.main(["cycle"])


def test_usage_errors_are_one_line_and_help_still_exits(capsys):
    _refused(capsys, ["cycle", "--phi-deg"], "rimless-jax cycle: error: argument --phi-deg: expected one argument")
    _refused(capsys, ["cycle", "--bogus"], "unrecognized arguments: --bogus")
    _refused(capsys, [], "required: command")
    with pytest.raises(SystemExit) as e:
        cli.main(["cycle", "--help"])
    assert e.value.code == 0


# --- 3. values that begin with a minus ----------------------------------------------------------


def test_leading_minus_values_parse(capsys):
    parse = cli.build_parser().parse_args
    assert parse(["cycle", "--slope-deg", "-2", "--phi-deg", "-1.5"]).phi_deg == -1.5
    assert parse(["design", "--lower", "-0.1,0.01", "--upper", "-1e-3,2"]).lower == "-0.1,0.01"
    assert parse(["simulate", "--x0", "-0.1,1.6,-0.5,0", "--kp", "-0"]).x0 == "-0.1,1.6,-0.5,0"
    assert parse(["cycle", "--phi", "-3"]).phi_deg == -3.0  # an abbreviation too
    assert parse(["cycle", "--set", "slope=-0.01"]).set == ["slope=-0.01"]
    # then validated as usual
    _refused(capsys, ["cycle", "--phi-deg", "-inf"], "argument --phi-deg: must be finite")
    _refused(capsys, ["design", "--lower", "-0.1,0.01"], "lower bound for l1 must be > 0, got -0.1")
    _refused(capsys, ["cycle", "--allow-outside", "--phi-deg", "nan"], "must be finite")


def test_non_finite_torso_angle_is_refused_even_outside_the_range():
    with pytest.raises(RimlessError, match="torso angle phi must be finite"):
        check_torso_angle(math.nan, WheelParams(), allow_outside=True)
    check_torso_angle(2.0, WheelParams(), allow_outside=True)


# --- 4. output paths, checked before the work ---------------------------------------------------


def _unwritable_dirs(tmp_path):
    """(existing file, a path under a file) and, unless root, (read-only dir, under a read-only dir)."""
    f = tmp_path / "a_file"
    f.write_text("x")
    cases = [(f, "is a file"), (f / "sub", "cannot write there")]
    if not ROOT:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        cases += [(ro, "cannot write there"), (ro / "new" / "deeper", "cannot write there")]
    return cases


def test_reproduce_refuses_an_unwritable_out_before_any_stage(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(rep, "STAGES", ())  # nothing may run
    for path, needle in _unwritable_dirs(tmp_path):
        _refused(capsys, ["reproduce", "--out", str(path)], str(path), needle)
    _refused(capsys, ["reproduce", "--out", ""], "empty path")


def test_simulate_plot_path_is_checked_before_the_simulation(capsys, tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    cases = [(f / "p.png", "does not exist"), (tmp_path, "is a directory"), (tmp_path / "p.xyz", "unknown figure format"),
             (tmp_path / "missing" / "p.png", "does not exist")]
    if not ROOT:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        cases.append((ro / "p.png", "cannot write there"))
    for path, needle in cases:
        _refused(capsys, ["simulate", "--steps", "1", "--plot", str(path), "--json"], str(path), needle)
    _refused(capsys, ["simulate", "--plot", ""], "empty path")


STAGE_SRC = '''
from pathlib import Path
CALLS = Path(__file__).with_suffix(".calls")

def run(out_dir, quick):
    CALLS.write_text(CALLS.read_text() + "x" if CALLS.exists() else "x")
    (Path(out_dir) / "fig.png").write_bytes(b"png")
    return {"value": 1.5 if quick else 2.5}
'''


@pytest.fixture
def stages(tmp_path, monkeypatch):
    """Two fake stages ``a`` and ``b`` (no numerics) that count their runs."""
    for m in ("boundary_stage_a", "boundary_stage_b"):
        (tmp_path / f"{m}.py").write_text(STAGE_SRC)
        sys.modules.pop(m, None)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(rep, "STAGES", (rep.Stage("a", "stage a", "boundary_stage_a"),
                                        rep.Stage("b", "stage b", "boundary_stage_b")))
    return tmp_path


def _runs(tmp_path, m):
    p = tmp_path / f"boundary_stage_{m}.calls"
    return len(p.read_text()) if p.exists() else 0


def test_an_unwritable_stage_directory_fails_that_stage_only(stages, capsys):
    out = stages / "res"
    out.mkdir()
    (out / "a").write_text("not a directory")  # fails for root too
    bad = ["a"]
    if not ROOT:
        (out / "b").mkdir()
        (out / "b").chmod(0o555)
        bad.append("b")
    # one process: the tracebacks that cannot go to error.log reach this stderr (a worker's would not)
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--jobs", "1"]) == 1
    err = capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    for n in bad:
        assert "error" in res["stages"][n] and res["stages"][n]["error_log"] is None
        assert f"stage {n} failed" in err and "traceback above" in err
    assert "Traceback" in err  # the tracebacks that could not go to error.log
    assert ROOT or set(res["stages"]) == {"a", "b"}
    if ROOT:
        assert res["stages"]["b"]["result"]["value"] == 1.5


# --- 5. corrupt and stale records ---------------------------------------------------------------


@pytest.mark.parametrize("text", ['{"format": 1, "qui', "[1]", "null", "\xff\xfe"])
def test_a_corrupt_record_is_missing_outside_only_and_recomputed_inside(stages, capsys, text):
    out = stages / "res"
    rep.reproduce(out, quick=True)
    (out / "b" / "stage.json").write_text(text)
    res = rep.reproduce(out, quick=True, only=["a"])  # b outside --only: left out, with a warning
    assert set(res["stages"]) == {"a"} and (out / "results.json").exists()
    assert "warning: stage b:" in capsys.readouterr().err
    rep.reproduce(out, quick=True, only=["b"])  # b selected: recomputed, with a warning
    assert _runs(stages, "b") == 2 and "warning: stage b:" in capsys.readouterr().err


def test_only_must_name_a_stage(stages, capsys):
    for only in (",", "", " , "):
        _refused(capsys, ["reproduce", "--out", str(stages / "res"), "--only", only], "names no stage")
    with pytest.raises(RimlessError, match="names no stage"):
        rep.reproduce(stages / "res", only=[])
    assert _runs(stages, "a") == 0


def test_records_carry_provenance_and_another_version_or_quick_is_not_reused(stages, capsys):
    out = stages / "res"
    res = rep.reproduce(out, quick=True)
    rec = json.loads((out / "a" / "stage.json").read_text())
    assert rec["version"] == res["version"] == rep.rimless_jax.__version__
    assert rec["commit"] == res["commit"] and (rec["commit"] is None or len(rec["commit"]) == 40)
    rec["version"] = "0.0.0-other"
    (out / "a" / "stage.json").write_text(json.dumps(rec))
    rep.reproduce(out, quick=True, only=["a"])
    assert _runs(stages, "a") == 2 and "rimless_jax 0.0.0-other" in capsys.readouterr().err
    # a full run does not report b's quick record (b outside --only)
    res = rep.reproduce(out, quick=False, only=["a"])
    assert set(res["stages"]) == {"a"} and res["stages"]["a"]["result"]["value"] == 2.5
    assert "stage b: left out of the report" in capsys.readouterr().err


def test_git_commit_never_fails(monkeypatch):
    def no_git(*a, **k):
        raise FileNotFoundError("git")

    monkeypatch.setattr(rep.subprocess, "run", no_git)
    assert rep.git_commit.__wrapped__() is None


# --- 6. fuzz: every numeric option that can be checked before numerics --------------------------

SET_NAMES = ("l1", "l2", "m1", "m2", "I1", "I2", "g", "slope", "n_spokes")
CASES = [
    # (argv with {} for the bad value, values that are allowed there so left out)
    *[([cmd, "--slope-deg", "{}"], ()) for cmd in ("cycle", "optimal-torso", "roa", "design", "simulate")],
    *[([cmd, "--set", f"{n}={{}}"], ()) for cmd in ("cycle", "optimal-torso", "simulate") for n in SET_NAMES],
    (["cycle", "--phi-deg", "{}"], ()),
    (["roa", "--phi-deg", "{}"], ()), (["roa", "--sections", "{}"], ()), (["roa", "--samples", "{}"], ()),
    (["roa", "--steps", "{}"], ()),
    (["design", "--lower", "{},0.01"], ()), (["design", "--upper", "0.40,{}"], ()),
    (["design", "--phi-range-deg", "{},20"], ()), (["design", "--max-iter", "{}"], ()),
    (["design", "--objective", "cot", "--speed", "{}"], ("1e300",)),  # refused only by the grid search
    (["simulate", "--phi-deg", "{}"], ()), (["simulate", "--steps", "{}"], ()),
    (["simulate", "--x0", "{},1.6,0.5,0"], ()),
    (["simulate", "--kp", "{}"], ("1e300",)), (["simulate", "--kd", "{}"], ("1e300",)),  # finite gains are allowed
    (["simulate", "--u-max", "{}"], ("1e300",)),
    (["manipulator", "--pareto", "{}"], ()),
]


def _not_a_number(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return True
    return False


TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=8).filter(
    lambda t: _not_a_number(t) and not t.startswith("-"))
BAD = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e300", "-1e300", "", "abc", "1,2", "NaN", "-Infinity"]), TEXT)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from(CASES), bad=BAD)
def test_fuzz_bad_numeric_options_are_one_line_exit_2(capsys, case, bad):
    argv, allowed = case
    assume(bad not in allowed)
    capsys.readouterr()  # capsys is shared by the examples: start from an empty capture
    _refused(capsys, [a.replace("{}", bad) for a in argv])


def test_many_spokes_gain_energy_at_impact_through_the_motor_impulse(capsys):
    """Issue 15: ``cycle --set n_spokes=1000`` reports a negative energy_lost_per_impact. Not a
    sign error: the locked-torso impact (eq. 4b) keeps φ̇ = 0 with an impulsive motor torque,
    whose work enters K⁺ − K⁻. To first order in α, num − den of ξ_r is
    2 α l1 (m2 l2 sin φ − m_t l1 α): positive (ξ_r > 1, energy gained) for small α."""
    import json
    import math

    from rimless_jax.cli import main
    from rimless_jax.model import WheelParams
    from rimless_jax.model.impact import xi_reduced

    phi = math.radians(18.26)
    for n in (10, 1000):
        p = WheelParams(n_spokes=n)
        a, mt = math.pi / n, float(p.m1 + p.m2)
        first_order = 2 * a * float(p.l1) * (float(p.m2 * p.l2) * math.sin(phi) - mt * float(p.l1) * a)
        xi = float(xi_reduced(phi, p))
        assert (xi > 1) == (first_order > 0)
        assert main(["cycle", "--set", f"n_spokes={n}", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert (out["energy_lost_per_impact"] < 0) == (xi > 1)  # K⁻ − K⁺ = K⁻ (1 − ξ_r²)
