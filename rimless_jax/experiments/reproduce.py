"""``rimless-jax reproduce``: every figure and table of the seeds, one resumable run.

A run is a fixed list of *stages* (nominal gait, slope sweep, controllers, closed loop,
regions of attraction, manipulator, mechanism design, independent checks). Each stage is
``run(out_dir, quick) -> dict`` of an experiment module; its result is written atomically to
``DIR/<stage>/stage.json`` as soon as it finishes, so an interrupted run loses at most the
stage in progress. A rerun reuses a finished stage when its record is intact and of the same
layout (:data:`FORMAT`), ``quick`` setting and package version, unless ``force``; any other
record is recomputed (a selected stage) or left out of the report (a stage outside ``only``),
with a warning on stderr. Records carry the package version and, when the package is a git
checkout, its commit. A stage that fails does not stop the others: its error is recorded
(traceback in ``DIR/<stage>/error.log``, or on stderr when that cannot be written) and the
run exits non-zero at the end. Finally ``results.json`` (every number of the report,
machine-readable) and ``report.md`` are written.
"""

from __future__ import annotations

import functools
import json
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

import rimless_jax
from rimless_jax.compilation_cache import enable_compilation_cache, unoptimised_code_in, usable_cores
from rimless_jax.errors import RimlessError
from rimless_jax.experiments.io import atomic_write_bytes, ensure_writable_dir, write_json
from rimless_jax.experiments.report import build_report
from rimless_jax.experiments.stages import STAGES, Stage

FORMAT = 1
"""Version of the stage.json layout; a change invalidates cached stages."""


@functools.cache
def git_commit() -> str | None:
    """The commit (``git rev-parse HEAD``) of the git checkout the package was imported from.

    Returns:
        The 40-hex commit, or None when the package is not the top of a checkout (an installed
        copy, even inside another repository), git is missing, or anything fails.
    """
    pkg = Path(rimless_jax.__file__).resolve().parent
    try:
        r = subprocess.run(["git", "-C", str(pkg), "rev-parse", "--show-toplevel", "HEAD"],
                           capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = r.stdout.splitlines()
    if r.returncode != 0 or len(lines) != 2 or Path(lines[0]).resolve() != pkg.parent:
        return None
    return lines[1].strip() or None


LIBRARIES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax", "optax", "cvxpy", "clarabel", "numpy", "scipy")
"""The libraries whose versions ``results.json`` and ``report.md`` record."""


def library_versions() -> dict[str, str | None]:
    """{name: installed version, or None when it is not installed} for :data:`LIBRARIES`."""
    from importlib import metadata

    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def provenance() -> dict:
    """What wrote a record: ``{"version": rimless_jax.__version__, "commit": git_commit()}``."""
    return {"version": rimless_jax.__version__, "commit": git_commit()}


def _log(msg: str) -> None:
    """A line on stderr that does not break the stage bar (tqdm.write), for logs and pipes alike."""
    from tqdm.auto import tqdm

    tqdm.write(msg, file=sys.stderr)


def _read_record(name: str, path: Path) -> dict | None:
    """The stage record at ``path``; None when there is none, or when it is corrupt (not JSON,
    not a JSON object: a truncated write, a stray edit), which is reported and then treated
    as missing."""
    try:
        rec = json.loads(path.read_text())
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, ValueError) as e:  # ValueError: JSONDecodeError, UnicodeDecodeError
        _log(f"warning: stage {name}: {path} is unreadable ({type(e).__name__}: {e}); treating it as missing")
        return None
    if not isinstance(rec, dict):
        _log(f"warning: stage {name}: {path} holds {json.dumps(rec)[:40]}, not a stage record; treating it as missing")
        return None
    return rec


def _not_reusable(rec: dict, quick: bool) -> str | None:
    """Why a stage record cannot stand for this run's stage (None: it can)."""
    if rec.get("format") != FORMAT:
        return f"its layout is format {rec.get('format')!r}, not {FORMAT}"
    if "result" not in rec:
        return "it holds no result"
    if rec.get("quick") != quick:
        return "it is from a --quick run and this is a full one" if rec.get("quick") else \
            "it is from a full run and this is a --quick one"
    version = rimless_jax.__version__
    if rec.get("version") != version:
        return f"it was written by rimless_jax {rec.get('version') or '(unknown version)'}, this is {version}"
    commit = git_commit()
    if rec.get("commit") and commit and rec["commit"] != commit:  # a development commit changes code, not version
        return f"it was written at commit {rec['commit'][:12]}, this is {commit[:12]}"
    return None


def _write_error_log(name: str, path: Path, text: str) -> str | None:
    """Write a failed stage's traceback to ``path``; if that fails too, put it on stderr.

    Returns:
        ``str(path)``, or None when it could not be written.
    """
    try:
        path.write_text(text)
        return str(path)
    except OSError as e:
        _log(f"warning: stage {name}: cannot write {path} ({e.strerror or e}); its traceback:\n{text}")
        return None


def run_stage(stage: Stage, out: Path, quick: bool, force: bool) -> dict:
    """Run one stage (or reuse its finished result) and return its stage record.

    A failure of the stage, or of writing its record, is recorded (``error``, and
    ``error_log``: the traceback's file, or None when it went to stderr) instead of raised.
    """
    stage_dir = out / stage.name
    record_path = stage_dir / "stage.json"
    rec = None if force else _read_record(stage.name, record_path)
    if rec is not None:
        why = _not_reusable(rec, quick)
        if why is None:
            rec["reused"] = True
            return rec
        _log(f"warning: stage {stage.name}: recomputing it: {record_path} is not reusable ({why})")
    base = {"format": FORMAT, "stage": stage.name, "quick": quick, **provenance()}
    t0 = time.perf_counter()
    try:
        stage_dir.mkdir(parents=True, exist_ok=True)
        result = stage.run(stage_dir, quick)
        rec = {**base, "seconds": time.perf_counter() - t0, "result": result}
        write_json(record_path, rec)
        (stage_dir / "error.log").unlink(missing_ok=True)
    except Exception as e:  # a failed stage must not lose the others
        rec = {**base, "seconds": time.perf_counter() - t0, "error": f"{type(e).__name__}: {e}".strip(),
               "error_log": _write_error_log(stage.name, stage_dir / "error.log", traceback.format_exc())}
    rec["reused"] = False
    return rec


def _earlier_records(out: Path, quick: bool, skip) -> dict[str, dict]:
    """The reusable records of the stages not run this time (not in ``skip``), to report too;
    a stage without one is left out, with a warning when a record is there but not reusable."""
    records = {}
    for s in STAGES:
        if quick and s.full_only:  # a full run's record: never in a quick report, nothing to rerun
            continue
        path = out / s.name / "stage.json"
        rec = None if s.name in skip else _read_record(s.name, path)
        if rec is None:
            continue
        why = _not_reusable(rec, quick)
        if why is not None:
            _log(f"warning: stage {s.name}: left out of the report: {path} is not reusable ({why}); "
                 f"rerun it with --only {s.name}")
            continue
        rec["reused"] = True
        records[s.name] = rec
    return records


MAX_AUTO_JOBS = 4
"""``jobs=None`` runs at most this many stages at once (each worker holds up to ~1.6 GB)."""


def default_jobs() -> int:
    """Worker processes for ``jobs=None``: the CPUs this process may use, at most :data:`MAX_AUTO_JOBS`."""
    return max(1, min(usable_cores(), MAX_AUTO_JOBS))


def _init_worker(cache: Path) -> None:
    """A stage worker's start: the run's persistent compilation cache (float64 comes with the import)."""
    enable_compilation_cache(cache)


def _run_stages(stages, out: Path, quick: bool, force: bool, jobs: int, done, starting) -> dict[str, dict]:
    """Run ``stages``, ``jobs`` at a time, calling ``done(stage, rec)`` as each finishes
    (and ``starting(stage)`` before each, when they run one after the other).

    ``jobs`` > 1: fresh (spawned) processes, since JAX cannot be forked once started, longest
    (``Stage.expected_seconds``: the quick or the full run's) first; each
    compiles its own programs, shared through the persistent cache. The stages are independent
    (each writes only its own folder). A worker that dies (killed, out of memory) fails the
    stages it had not finished, not the run.
    """
    records: dict[str, dict] = {}
    if jobs <= 1 or len(stages) <= 1:
        for stage in stages:
            starting(stage)
            records[stage.name] = rec = run_stage(stage, out, quick, force)
            done(stage, rec)
        return records
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(stages)), mp_context=ctx, initializer=_init_worker,
                             initargs=(out / ".jax_cache",)) as pool:
        longest_first = sorted(stages, key=lambda stage: -stage.expected_seconds(quick))
        futures = {pool.submit(run_stage, stage, out, quick, force): stage for stage in longest_first}
        for fut in as_completed(futures):
            stage = futures[fut]
            try:
                rec = fut.result()
            except Exception as e:  # the worker process died (BrokenProcessPool), or the record did not pickle
                rec = {"format": FORMAT, "stage": stage.name, "quick": quick, **provenance(), "seconds": 0.0,
                       "error": f"{type(e).__name__}: {e}".strip() + " (the stage's worker process failed)",
                       "error_log": None, "reused": False}
            records[stage.name] = rec
            done(stage, rec)
    return records


def reproduce(out_dir: str | Path = "results", quick: bool = False, force: bool = False,
              only: list[str] | None = None, quiet: bool = False, jobs: int | None = 1) -> dict:
    """Run the stages (all, or those named in ``only``); write results.json and report.md.

    Arguments:
        out_dir: the output directory (created; checked writable before any stage runs).
        quick: coarser grids and fewer samples in every stage, compiled without LLVM optimisation
            (``compilation_cache.unoptimised_code_in``: stage workers always; stages run in this
            process — ``jobs=1`` or a single stage — only if JAX's CPU backend starts during the
            run, and then this process stays at level 0).
        force: recompute stages even when a reusable record exists.
        only: the names of the stages to run (None: all, except the full-run-only stages
            ``Stage.full_only`` when ``quick``); the other stages' reusable records are reported too.
        quiet: no stage bar and no per-stage progress lines (warnings and failures still print).
        jobs: stages run at once, each in its own process (1: one after the other in this
            process; None: :func:`default_jobs`). The stages compile separately (each worker its
            own programs), so on 2 cores two jobs take the quick run from 113 s (one process, XLA's default level) to
            ~60-85 s (2026-12-21; benchmarks/README.md).

    Returns:
        The ``results.json`` object: ``quick``, ``version``, ``commit``, ``machine``, ``libraries`` and
        ``stages`` {name: record}.

    Raises:
        RimlessError: an unknown stage name, ``only`` empty, a full-run-only stage named with
            ``quick``, or ``out_dir`` not a writable
            directory (a file, under a file, read-only).
    """
    names = [s.name for s in STAGES]
    if only is not None and not only:
        raise RimlessError(f"only=[] names no stage (None runs all of them); stages are: {', '.join(names)}")
    for n in only or []:
        if n not in names:
            raise RimlessError(f"unknown stage {n!r}; stages are: {', '.join(names)}")
    full_only = [s.name for s in STAGES if s.full_only and quick and only is not None and s.name in only]
    if full_only:
        raise RimlessError(f"stage {', '.join(full_only)} runs in full runs only (its time budget); drop --quick")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise RimlessError(f"jobs must be None (one per CPU, at most {MAX_AUTO_JOBS}) or an integer >= 1, got {jobs!r}")
    jobs = default_jobs() if jobs is None else jobs
    stages = [s for s in STAGES if (not only or s.name in only) and not (quick and s.full_only)]
    out = ensure_writable_dir(out_dir, "output directory")
    enable_compilation_cache(out / ".jax_cache")
    t_start = time.perf_counter()
    from tqdm.auto import tqdm

    # the stage bar (ETA) only on a terminal; the per-stage lines are logged either way
    progress = (lambda msg: None) if quiet else _log
    bar = tqdm(total=len(stages), desc="reproduce", unit="stage", disable=True if quiet else None, leave=False)
    if jobs > 1 and len(stages) > 1:
        progress(f"running {len(stages)} stages, {min(jobs, len(stages))} at a time: "
                 + ", ".join(s.name for s in stages))
    finished = []

    def done(stage, rec):
        finished.append(stage.name)
        bar.update()
        how = "reused" if rec["reused"] else f"{rec['seconds']:.1f} s"
        progress(f"[{len(finished)}/{len(stages)}] {stage.name} ({stage.title}): "
                 f"{'FAILED: ' + rec['error'] if 'error' in rec else 'done'} ({how})")

    # the quick run is compile-bound: no LLVM optimisation of its code (compilation_cache)
    with unoptimised_code_in(quick):
        records = _run_stages(stages, out, quick, force, jobs, done,
                              starting=lambda stage: progress(f"    {stage.name}: {stage.title} ..."))
    bar.close()
    progress(f"{len(stages)} stages, total {time.perf_counter() - t_start:.1f} s")
    # Stages not run this time but finished earlier still belong in the report.
    records.update(_earlier_records(out, quick, skip=records))
    results = {
        "quick": quick,
        **provenance(),
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "libraries": library_versions(),
        "stages": {n: records[n] for n in names if n in records},
    }
    write_json(out / "results.json", results)
    atomic_write_bytes(out / "report.md", build_report(results, out).encode())
    return results
