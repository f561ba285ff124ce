"""``rimless-jax reproduce``'s runner: atomic stage records, resume, failures kept apart."""

import json
import math
import os
import sys

import pytest

from rimless_jax import cli
from rimless_jax.experiments import reproduce as rep
from rimless_jax.experiments.io import write_json

STAGE_SRC = '''
from pathlib import Path
CALLS = Path(__file__).with_suffix(".calls")

def run(out_dir, quick):
    CALLS.write_text(CALLS.read_text() + "x" if CALLS.exists() else "x")
    (Path(out_dir) / "fig.png").write_bytes(b"png")
    return {"value": 1.5 if quick else 2.5, "figures": ["fig.png"], "notes": ["a note"]}
'''

BAD_SRC = '''
from rimless_jax.errors import RimlessError

def run(out_dir, quick):
    raise RimlessError("no gait on this slope")
'''


@pytest.fixture
def fake_stages(tmp_path, monkeypatch):
    (tmp_path / "fake_ok_stage.py").write_text(STAGE_SRC)
    (tmp_path / "fake_bad_stage.py").write_text(BAD_SRC)
    monkeypatch.syspath_prepend(str(tmp_path))
    for m in ("fake_ok_stage", "fake_bad_stage"):
        sys.modules.pop(m, None)
    stages = (rep.Stage("ok", "a stage that works", "fake_ok_stage"),
              rep.Stage("bad", "a stage that fails", "fake_bad_stage"))
    monkeypatch.setattr(rep, "STAGES", stages)
    return tmp_path


def _calls(tmp_path):
    return len((tmp_path / "fake_ok_stage.calls").read_text())


def test_failed_stage_is_recorded_and_others_kept(fake_stages, capsys):
    """Both stages in worker processes (the CLI's default on 2 cores and more), as on a user's machine."""
    out = fake_stages / "res"
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--jobs", "2"]) == 1
    err = capsys.readouterr().err
    assert "stage bad failed: RimlessError: no gait on this slope" in err
    res = json.loads((out / "results.json").read_text())
    assert res["stages"]["ok"]["result"]["value"] == 1.5
    assert "no gait on this slope" in res["stages"]["bad"]["error"]
    assert "Traceback" in (out / "bad" / "error.log").read_text()
    report = (out / "report.md").read_text()
    assert "FAILED: RimlessError" in report and "ok/fig.png" in report and "a note" in report


def test_rerun_reuses_finished_stages_unless_forced_or_quick_changes(fake_stages):
    out = fake_stages / "res"
    rep.reproduce(out, quick=True)
    assert _calls(fake_stages) == 1
    res = rep.reproduce(out, quick=True)
    assert _calls(fake_stages) == 1 and res["stages"]["ok"]["reused"]
    rep.reproduce(out, quick=True, force=True)
    assert _calls(fake_stages) == 2
    res = rep.reproduce(out, quick=False)  # a quick result is not a full result
    assert _calls(fake_stages) == 3 and res["stages"]["ok"]["result"]["value"] == 2.5


def test_only_runs_named_stages_and_keeps_earlier_ones(fake_stages, capsys):
    out = fake_stages / "res"
    rep.reproduce(out, quick=True, only=["ok"])
    res = rep.reproduce(out, quick=True, only=["bad"])
    assert res["stages"]["ok"]["reused"] and "error" in res["stages"]["bad"]
    assert cli.main(["reproduce", "--out", str(out), "--only", "nope"]) == 2
    assert "unknown stage 'nope'" in capsys.readouterr().err
    for bad in ("0", "-2", "two", "1.5"):
        assert cli.main(["reproduce", "--out", str(out), "--jobs", bad]) == 2
        assert "--jobs must be 'auto' or an integer >= 1" in capsys.readouterr().err
    for bad in (0, True, 2.0):
        with pytest.raises(rep.RimlessError, match="jobs must be None"):
            rep.reproduce(out, jobs=bad)


def test_truncated_stage_record_is_recomputed(fake_stages):
    out = fake_stages / "res"
    rep.reproduce(out, quick=True, only=["ok"])
    (out / "ok" / "stage.json").write_text('{"format": 1, "qui')  # as if killed mid-write
    rep.reproduce(out, quick=True, only=["ok"])
    assert _calls(fake_stages) == 2


def test_json_writer_is_strict(tmp_path):
    import numpy as np

    p = write_json(tmp_path / "a.json", {"x": np.float64("nan"), "y": np.arange(3), "z": (1, 2.5)})
    assert json.loads(p.read_text()) == {"x": None, "y": [0, 1, 2], "z": [1, 2.5]}
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]


def test_report_rows_are_the_results_numbers_with_a_match_column(fake_stages):
    """report.md is built from results.json alone: a seed row shows our number from the record,
    ours − seed, and ✓ only when ours rounds to the seed's printed digits; provenance and the
    out-of-scope seed figures are listed."""
    from rimless_jax.experiments.report import build_report, matches
    from rimless_jax.model import paper

    out = fake_stages / "res"
    res = rep.reproduce(out, quick=True, only=["ok"])
    assert res["libraries"]["jax"] and res["version"]
    near, far = paper.THETA_DOT_STAR + 0.004, paper.THETA_DOT_STAR + 0.2
    for ours, verdict in ((near, "✓"), (far, "differs")):
        res["stages"]["gait"] = {"result": {"paper_phi_level": {"theta_dot": ours}}}
        text = build_report(res, out)
        row = next(line for line in text.splitlines() if line.startswith("| θ̇* (rad/s) at the paper's φ0"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[2]) == pytest.approx(ours, abs=5e-5)  # fmt keeps 5 significant digits
        assert float(cells[3].replace("−", "-")) == pytest.approx(ours - paper.THETA_DOT_STAR, rel=1e-2)
        assert cells[4] == verdict == matches(paper.THETA_DOT_STAR, ours)
    assert "jax " in text and "Seed figures out of scope" in text and "prototype (hardware)" in text
    assert matches(18.26, 18.2649) == "✓" and matches(18.26, 18.2651) == "differs" and matches(None, 1.0) == "—"


def test_quiet_reproduce_prints_no_progress_but_failures(fake_stages, capsys):
    out = fake_stages / "res"
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--quiet", "--jobs", "1"]) == 1
    got = capsys.readouterr()
    assert got.out == "" and "stage bad failed" in got.err and "[1/2]" not in got.err
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--jobs", "1"]) == 1
    got = capsys.readouterr()
    assert "[1/2] ok" in got.err and "wrote" in got.out


def test_walking_gif_covers_every_step_with_a_counter(tmp_path, monkeypatch):
    """The GIF spreads its frames over the whole run (issue 15: it used to stop after 60 frames
    of real time) and shows the step it is in."""
    import numpy as np
    from PIL import Image

    from rimless_jax.model import WheelParams
    from rimless_jax.plotting import animate_walk

    p = WheelParams()
    n_phases, per = 2 * 30, 20  # 30 steps over 15 s: 180 frames of real time at 12 fps
    seg = np.repeat(np.arange(n_phases), per)
    t = np.linspace(0.0, 15.0, seg.size)
    s = np.tile(np.linspace(0.0, 1.0, per), n_phases)
    theta = np.where(seg % 2 == 0, -p.alpha * s, p.alpha * (1 - s))  # 0 → −α, then +α → 0
    X = np.stack([theta, np.full_like(theta, 0.3), -np.ones_like(theta), np.zeros_like(theta)], 1)
    import matplotlib.text

    shown, set_text = [], matplotlib.text.Text.set_text
    monkeypatch.setattr(matplotlib.text.Text, "set_text", lambda self, s: (shown.append(str(s)), set_text(self, s))[1])
    frames = animate_walk(tmp_path / "walk.gif", t, X, seg, p, max_frames=40)
    steps = [txt for txt in shown if txt.startswith("step ")]
    assert frames == len(steps) == 40
    assert steps[0].startswith("step 1/30") and steps[-1].startswith("step 30/30, t = 15.00 s")
    with Image.open(tmp_path / "walk.gif") as gif:
        assert gif.n_frames >= 2  # Pillow merges identical frames; the file has the animation


def test_a_record_from_another_commit_is_recomputed(fake_stages, monkeypatch):
    out = fake_stages / "res"
    monkeypatch.setattr(rep, "git_commit", lambda: "a" * 40)
    rep.reproduce(out, quick=True, only=["ok"])
    rep.reproduce(out, quick=True, only=["ok"])
    assert _calls(fake_stages) == 1  # same commit: reused
    monkeypatch.setattr(rep, "git_commit", lambda: "b" * 40)
    res = rep.reproduce(out, quick=True, only=["ok"])
    assert _calls(fake_stages) == 2 and res["stages"]["ok"]["commit"] == "b" * 40


def test_continuation_rows_are_the_stage_record(fake_stages):
    """The continuation stage's located points and their truths go into report.md as recorded."""
    from rimless_jax.experiments.report import build_report

    out = fake_stages / "res"
    res = rep.reproduce(out, quick=True, only=["ok"])
    res["stages"]["continuation"] = {"result": {
        "dt_gain": {"K_plus": {"continuation": -0.1495800696, "linearised": -0.1495800691, "difference": -5e-10},
                    "K_minus": {"continuation": 0.7769669347, "linearised": 0.7769669348, "difference": -1e-10},
                    "crossing": [{"side": 1, "end": "walking_boundary", "points": 14, "K_range": [-0.1494, -0.0864],
                                  "max_theta_dot_error": 1.77e-13, "stability": "all unstable"}]},
        "phi_branch": {"walking_boundary": {"continuation": 0.2412006328, "closed_form": 0.2412006327,
                                            "difference": 8e-12}}}}
    rows = {r.split("|")[1].strip(): [c.strip() for c in r.strip("|").split("|")]
            for r in build_report(res, out).splitlines() if r.startswith("| ")}
    kp = rows["DT gain (s) at the branch point K₊ (multiplier +1), by continuation"]
    assert float(kp[2]) == -0.1495800696 and "-0.1495800691" in kp[5]
    cross = rows["crossing branch at K₊ towards larger K: largest θ̇ error against θ̇*(φ) (rad/s)"]
    assert float(cross[2]) == 1.77e-13 and "walking_boundary" in cross[5] and "all unstable" in cross[5]
    wb = rows["walking boundary φ_min (deg), end of the open-loop branch in φ"]
    assert float(wb[2]) == pytest.approx(math.degrees(0.2412006328), abs=1e-8)
    assert rows["full model under PFL: Neimark–Sacker k_d (1/s), continued from 2 to 0.001"][5] == "full run only"


def test_parallel_runs_start_the_longest_stage_of_that_run_first(tmp_path, monkeypatch):
    """The order the pool starts stages in follows the quick or the full run's times (the full run's
    longest stage, metastability, ~16 of its 23 minutes on 2 cores, ended the run it started last)."""
    import concurrent.futures as cf

    submitted = []

    class Pool:  # records the submission order; runs nothing
        def __init__(self, *a, **kw):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, stage, *args):
            submitted.append(stage.name)
            fut = cf.Future()
            fut.set_result({"stage": stage.name})
            return fut

    monkeypatch.setattr(cf, "ProcessPoolExecutor", Pool)
    stages = (rep.Stage("a", "", "m", seconds=30, seconds_full=10), rep.Stage("b", "", "m", seconds=5, seconds_full=900),
              rep.Stage("c", "", "m", seconds=20, seconds_full=50))
    for quick, order in ((True, ["a", "c", "b"]), (False, ["b", "c", "a"])):
        submitted.clear()
        rep._run_stages(stages, tmp_path, quick, False, 2, lambda s, r: None, lambda s: None)
        assert submitted == order


@pytest.mark.parametrize("quick", [True, False])
def test_quick_stage_workers_compile_unoptimised_code_and_the_flags_are_restored(tmp_path, monkeypatch, quick):
    """The quick run's stages (started inside ``_run_stages``: the worker processes inherit the
    environment) get XLA's optimisation level 0 (it is compile-bound); the full run's see XLA_FLAGS
    unchanged; an explicit level is kept; afterwards XLA_FLAGS is what it was, unset included, also
    when the stages raise."""
    seen = []

    def stages(*a, **kw):
        seen.append(os.environ.get("XLA_FLAGS"))
        if len(seen) == 4:
            raise RuntimeError("a stage runner that fails")
        return {}

    monkeypatch.setattr(rep, "_run_stages", stages)
    befores = (None, "--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=3", None)
    for before in befores:
        if before is None:
            monkeypatch.delenv("XLA_FLAGS", raising=False)
        else:
            monkeypatch.setenv("XLA_FLAGS", before)
        if len(seen) == 3:
            with pytest.raises(RuntimeError, match="fails"):
                rep.reproduce(tmp_path / "out", quick=quick, only=["gait"], quiet=True)
        else:
            rep.reproduce(tmp_path / "out", quick=quick, only=["gait"], quiet=True)
        assert os.environ.get("XLA_FLAGS") == before
    level0 = "--xla_backend_optimization_level=0"
    if quick:
        assert seen[0] == level0 and seen[1] == befores[1] + " " + level0 and seen[2] == befores[2] and seen[3] == level0
    else:
        assert seen == list(befores)


def test_full_model_roa_rows_are_the_stage_record(fake_stages):
    """The full run's full_roa stage (experiments.roa.full_record of run_full's summary) goes into report.md
    as recorded; without it (a quick run) the rows say "full run only"."""
    from rimless_jax.experiments.report import build_report
    from rimless_jax.experiments.roa import FULL_REPORT_KEYS, full_record

    def loop(frac, vol, cert):
        return {"volume_fraction": frac, "empirical_volume": 8.4 * frac, "empirical_volume_standard_error": 0.0123,
                "box_volume": 8.4, "n_samples": 20000, "fixed_point": [0.3, -1.07, 0.0], "multipliers": [0.28],
                "certified_volume": cert, "certified_fraction_of_empirical": None if cert is None else cert / vol,
                "certified_sound": None if cert is None else True, "certified_samples_inside": 3 if cert else 0,
                "certified_reason": "" if cert else "not computed for the CT reference", "seconds": 1.0,
                "box": [[0, 1]] * 3}  # a key full_record drops
    summary = {"full": {"dt": loop(0.97106, 8.157, 1.5047e-4), "ct": loop(0.99518, 8.36, None)}}
    rec = full_record(summary)
    assert set(rec["dt"]) == set(FULL_REPORT_KEYS) and rec["ct"]["volume_fraction"] == 0.99518
    out = fake_stages / "res"
    res = rep.reproduce(out, quick=True, only=["ok"])
    rows = lambda: {r.split("|")[1].strip(): [c.strip() for c in r.strip("|").split("|")]
                    for r in build_report(res, out).splitlines() if r.startswith("| ")}
    key = "full model under PFL ({} reference): 3-D ROA, recovered fraction of the sampling box"
    assert rows()[key.format("DT")][5] == "full run only"
    res["stages"]["full_roa"] = {"result": {"full_model_roa": rec}}
    r = rows()
    assert float(r[key.format("DT")][2]) == 0.97106 and "20000 samples" in r[key.format("DT")][5]
    assert float(r[key.format("CT")][2]) == 0.99518
    cert = r["full model under PFL (DT reference): proven ellipsoid volume (rad·(rad/s)²)"]
    assert float(cert[2]) == pytest.approx(1.5047e-4, rel=5e-3) and "sound: yes" in cert[5] and "3 samples inside" in cert[5]
    assert "not computed for the CT reference" in r["full model under PFL (CT reference): proven inner estimate"][5]
    rec["dt"].update(certified_samples_inside=0, certified_sound=None)  # a tiny ellipsoid no sample hits
    assert "cannot check it" in rows()["full model under PFL (DT reference): proven ellipsoid volume (rad·(rad/s)²)"][5]


def test_every_stage_module_has_a_run_function():
    import importlib

    for s in rep.STAGES:
        assert callable(importlib.import_module(s.module).run), s.name


def test_the_cli_refuses_a_full_only_stage_in_a_quick_run(tmp_path, capsys):
    assert cli.main(["reproduce", "--quick", "--only", "full_roa", "--out", str(tmp_path / "res")]) == 2
    assert "full_roa runs in full runs only" in capsys.readouterr().err and not (tmp_path / "res").exists()


def test_a_full_only_stage_is_skipped_by_quick_runs_and_refused_by_name(fake_stages, monkeypatch, capsys):
    stages = (rep.Stage("ok", "a stage that works", "fake_ok_stage"),
              rep.Stage("long", "a full-run stage", "fake_ok_stage", full_only=True))
    monkeypatch.setattr(rep, "STAGES", stages)
    out = fake_stages / "res"
    assert set(rep.reproduce(out, quick=True)["stages"]) == {"ok"} and _calls(fake_stages) == 1
    with pytest.raises(rep.RimlessError, match="long runs in full runs only"):
        rep.reproduce(out, quick=True, only=["long"])
    full = rep.reproduce(fake_stages / "full", quick=False)["stages"]
    assert set(full) == {"ok", "long"} and full["long"]["result"]["value"] == 2.5
    capsys.readouterr()
    # a quick run in the full run's folder reports neither the full-only record nor a warning about it
    assert set(rep.reproduce(fake_stages / "full", quick=True)["stages"]) == {"ok"}
    assert "long" not in capsys.readouterr().err
