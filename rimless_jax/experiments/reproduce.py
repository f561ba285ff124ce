"""``rimless-jax reproduce``: every figure and table of the seeds, one resumable run.

A run is a fixed list of *stages* (nominal gait, slope sweep, controllers, closed loop,
regions of attraction, manipulator, mechanism design, independent checks). Each stage is
``run(out_dir, quick) -> dict`` of an experiment module; its result is written atomically to
``DIR/<stage>/stage.json`` as soon as it finishes, so an interrupted run loses at most the
stage in progress and a rerun reuses every finished stage (same ``quick`` setting) unless
``force``. A stage that fails does not stop the others: its error is recorded (traceback in
``DIR/<stage>/error.log``) and the run exits non-zero at the end. Finally ``results.json``
(every number of the report, machine-readable) and ``report.md`` are written.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import traceback
from pathlib import Path

from rimless_jax.compilation_cache import enable_compilation_cache
from rimless_jax.errors import RimlessError
from rimless_jax.experiments.io import atomic_write_bytes, write_json
from rimless_jax.experiments.report import build_report
from rimless_jax.experiments.stages import STAGES, Stage

FORMAT = 1
"""Version of the stage.json layout; a change invalidates cached stages."""


def _bar(done: int, total: int, width: int = 24) -> str:
    k = round(width * done / total)
    return "[" + "#" * k + "-" * (width - k) + f"] {done}/{total}"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_stage(stage: Stage, out: Path, quick: bool, force: bool) -> dict:
    """Run one stage (or reuse its finished result) and return its stage record."""
    stage_dir = out / stage.name
    record_path = stage_dir / "stage.json"
    if record_path.exists() and not force:
        try:
            rec = json.loads(record_path.read_text())
        except ValueError:
            rec = {}
        if rec.get("format") == FORMAT and rec.get("quick") == quick and "result" in rec:
            rec["reused"] = True
            return rec
    stage_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        result = stage.run(stage_dir, quick)
        rec = {"format": FORMAT, "stage": stage.name, "quick": quick,
               "seconds": time.perf_counter() - t0, "result": result}
        write_json(record_path, rec)
        (stage_dir / "error.log").unlink(missing_ok=True)
    except Exception as e:  # a failed stage must not lose the others
        (stage_dir / "error.log").write_text(traceback.format_exc())
        rec = {"format": FORMAT, "stage": stage.name, "quick": quick,
               "seconds": time.perf_counter() - t0,
               "error": f"{type(e).__name__}: {e}".strip()}
    rec["reused"] = False
    return rec


def reproduce(out_dir: str | Path = "results", quick: bool = False, force: bool = False,
              only: list[str] | None = None) -> dict:
    """Run the stages (all, or those named in ``only``); write results.json and report.md."""
    names = [s.name for s in STAGES]
    for n in only or []:
        if n not in names:
            raise RimlessError(f"unknown stage {n!r}; stages are: {', '.join(names)}")
    stages = [s for s in STAGES if not only or s.name in only]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    enable_compilation_cache(out / ".jax_cache")
    records: dict[str, dict] = {}
    t_start = time.perf_counter()
    for i, stage in enumerate(stages):
        _log(f"{_bar(i, len(stages))}  {stage.name}: {stage.title} ...")
        rec = run_stage(stage, out, quick, force)
        records[stage.name] = rec
        how = "reused" if rec["reused"] else f"{rec['seconds']:.1f} s"
        _log(f"    {stage.name}: {'FAILED: ' + rec['error'] if 'error' in rec else 'done'} ({how})")
    _log(f"{_bar(len(stages), len(stages))}  total {time.perf_counter() - t_start:.1f} s")
    # Stages not run this time but finished earlier still belong in the report.
    for s in STAGES:
        p = out / s.name / "stage.json"
        if s.name not in records and p.exists():
            rec = json.loads(p.read_text())
            if rec.get("format") == FORMAT:
                rec["reused"] = True
                records[s.name] = rec
    results = {
        "quick": quick,
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "stages": {n: records[n] for n in names if n in records},
    }
    write_json(out / "results.json", results)
    atomic_write_bytes(out / "report.md", build_report(results, out).encode())
    return results
