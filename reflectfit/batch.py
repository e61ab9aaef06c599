"""Many objects: ``reflectfit batch JOBS.csv --out DIR`` on Ray (SPEC §8).

Defines :class:`Job`, :func:`read_jobs`, :func:`run_job`, :func:`run_batch`, :func:`write_results`,
:data:`RESULT_COLUMNS` and :data:`JOB_COLUMNS`.

JOBS.csv
--------
Header ``name,captures,scenes,camera,saturation,mask`` (only ``name``, ``captures`` and ``scenes`` are
required; columns may come in any order), one row per job. ``captures`` and ``scenes`` hold one path or several
separated by ``;`` (fitted jointly, as ``reflectfit estimate``); empty ``camera``/``saturation``/``mask`` cells
take the defaults of ``estimate`` (built-in camera, a detected clipping plateau, no mask). Paths are relative to
JOBS.csv. Lines starting with ``#`` are comments.

What is bad input of the batch itself (exit 2, nothing runs) and what is a failing job
--------------------------------------------------------------------------------------
JOBS.csv missing or unreadable, a header without ``name``/``captures``/``scenes`` or with an unknown column (a
misspelt ``saturaton`` would otherwise be dropped silently), no job, an empty or duplicate name, or a name that
is not a plain folder name: the batch stops before running anything. Everything about one job's content — a
missing or unreadable file, a capture that does not match its scene, a saturation that is not a number, a
failure inside the estimate — fails that job only, with its one-line message in results.csv.

Execution
---------
Each job runs :func:`run_job` as one Ray task (``num_cpus=1``, no retries). By default a local Ray instance is
started with N = ``workers`` CPUs (default: all CPUs), so N jobs run at once and each task sizes Dr.Jit's thread
pool to its share, ``max(1, cpus // N)`` (``dr.set_thread_count``); the Mitsuba variant of the calling process
is set inside every task (each Ray worker is its own process). With ``address`` the tasks go to an existing Ray
cluster, which must have reflectfit installed and see the job files under the same paths; each task then uses
one thread and ``workers`` (if given) caps the number of jobs in flight.

A job writes DIR/NAME/ exactly as ``reflectfit estimate --out DIR/NAME`` would (through the same staged,
all-or-nothing writer), so a failed job leaves no params.json and a job with DIR/NAME/params.json is finished:
it is skipped on a rerun unless ``force``. DIR/results.csv (:data:`RESULT_COLUMNS`) is rewritten after every
finished job, so an interrupted batch leaves an accurate record.
"""

import csv
import io
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ._files import atomic_path, ensure_out_dir, require_readable
from .errors import InputError, ReflectfitError

__all__ = ["Job", "read_jobs", "run_job", "run_batch", "write_results", "summary_table", "JOB_COLUMNS",
           "RESULT_COLUMNS", "RAY_HELP"]

#: Columns of JOBS.csv (SPEC §8); the first three are required.
JOB_COLUMNS = ("name", "captures", "scenes", "camera", "saturation", "mask")
#: Columns of DIR/results.csv (SPEC §8).
RESULT_COLUMNS = ("name", "status", "message", "seconds", "alpha", "beta", "gamma", "n", "gamma_stderr",
                  "n_determined", "residual")
#: What to do when Ray is not installed.
RAY_HELP = "reflectfit batch needs Ray: pip install 'reflectfit[batch]' (or: pip install ray tqdm)"

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+=-]*$")


@dataclass
class Job:
    """One row of JOBS.csv, with its paths resolved against the file's folder.

    Attributes
    ----------
    name : str
        Output folder name (DIR/NAME).
    captures, scenes : list of str
        Capture files and scene files, one scene per capture (paths as resolved).
    camera : str or None
        Camera CSV; ``None``: the built-in camera.
    saturation : float or None
        Saturation level (band units); ``None``: detected.
    mask : str or None
        Mask image.
    problem : str or None
        A one-line reason the row cannot run (the job then fails with it; the others run).
    line : int
        Line number in JOBS.csv.
    """

    name: str
    captures: list = field(default_factory=list)
    scenes: list = field(default_factory=list)
    camera: str = None
    saturation: float = None
    mask: str = None
    problem: str = None
    line: int = 0


def read_jobs(path):
    """Read JOBS.csv (see the module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of Job
        Raises :class:`~reflectfit.errors.InputError` (one line) when the file itself is bad input.
    """
    require_readable(path, "jobs file")
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read jobs file ({exc})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: empty jobs file (expected a header {','.join(JOB_COLUMNS)})")
    try:
        rows = list(csv.reader(io.StringIO("\n".join(ln for _, ln in lines))))
    except csv.Error as exc:
        raise InputError(f"{path}: not a readable CSV file ({exc})") from None
    header = [h.strip().lower() for h in rows[0]]
    unknown = [h for h in header if h not in JOB_COLUMNS]
    missing = [h for h in JOB_COLUMNS[:3] if h not in header]
    if unknown or missing:
        what = (f"unknown column(s) {', '.join(repr(h) for h in unknown)}" if unknown
                else f"missing column(s) {', '.join(missing)}")
        raise InputError(f"{path}: {what}; the header must be {','.join(JOB_COLUMNS)}")
    if len(set(header)) != len(header):
        raise InputError(f"{path}: a column appears twice in the header")
    base = Path(path).resolve().parent
    jobs, seen = [], {}
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        if len(row) > len(header):
            raise InputError(f"{path}: line {lineno} has {len(row)} cells but the header has {len(header)}")
        cells = {h: (row[i].strip() if i < len(row) else "") for i, h in enumerate(header)}
        name = cells.get("name", "")
        if not name:
            raise InputError(f"{path}: line {lineno}: empty job name")
        if not _NAME.match(name) or name in (".", ".."):
            raise InputError(f"{path}: line {lineno}: job name '{name}' is not a plain folder name (letters, "
                             "digits and _ . + = -, not starting with . or -)")
        if name in seen:
            raise InputError(f"{path}: line {lineno}: job name '{name}' is used already on line {seen[name]}")
        seen[name] = lineno
        jobs.append(_job_from_cells(name, cells, base, f"{path} line {lineno}", lineno))
    if not jobs:
        raise InputError(f"{path}: no jobs (only a header)")
    return jobs


def _job_from_cells(name, cells, base, where, lineno):
    """A :class:`Job` from one row's cells; what is wrong with the row goes into ``problem``."""

    def paths(cell):
        return [str((base / p.strip()).resolve()) if not os.path.isabs(p.strip()) else p.strip()
                for p in cell.split(";") if p.strip()]

    def one(cell):
        return paths(cell)[0] if cell else None

    job = Job(name=name, captures=paths(cells.get("captures", "")), scenes=paths(cells.get("scenes", "")),
              camera=one(cells.get("camera", "")), mask=one(cells.get("mask", "")), line=lineno)
    sat = cells.get("saturation", "")
    if sat:
        try:
            job.saturation = float(sat)
        except ValueError:
            job.problem = f"{where}: saturation '{sat}' is not a number"
        else:
            if not (math.isfinite(job.saturation) and job.saturation > 0):
                job.problem = f"{where}: saturation '{sat}' must be a finite number > 0"
    if not job.captures:
        job.problem = f"{where}: no capture given"
    elif not job.scenes:
        job.problem = f"{where}: no scene given"
    elif len(job.captures) != len(job.scenes):
        job.problem = (f"{where}: {len(job.captures)} capture(s) but {len(job.scenes)} scene file(s) (one scene "
                       "per capture, separated by ;)")
    return job


def _one_line(exc):
    """The one-line message of an exception raised by a job."""
    msg = " ".join(str(exc).split())
    if isinstance(exc, ReflectfitError):
        return msg[:500] or type(exc).__name__
    return f"internal error: {type(exc).__name__}: {msg[:300]}"


def run_job(job, out_dir, *, threads=None, variant=None, options=None):
    """Run one job: ``reflectfit estimate`` of its captures into ``out_dir``/NAME.

    Never raises for a failing job: the failure is the returned row's ``message``.

    Parameters
    ----------
    job : Job
    out_dir : str
        The batch's output folder (the job writes ``out_dir/job.name/``).
    threads : int, optional
        Size of Dr.Jit's thread pool for this job (``dr.set_thread_count``); ``None``: leave it.
    variant : str, optional
        Mitsuba variant to set first (each Ray worker is a process of its own); ``None``: the default.
    options : dict, optional
        Further keyword arguments of :func:`reflectfit.pipeline.estimate.estimate` (e.g. ``refine_iterations``).

    Returns
    -------
    dict
        A results row (:data:`RESULT_COLUMNS`; numbers as floats, ``None`` where unknown).
    """
    t0 = time.perf_counter()
    row = {"name": job.name, "status": "error", "message": "", "seconds": None}
    try:
        if job.problem:
            raise InputError(job.problem)
        import drjit as dr

        from ._variant import set_variant

        if threads:
            dr.set_thread_count(int(threads))
        set_variant(variant)
        params, quality = _estimate_job(job, Path(out_dir) / job.name, options or {})
        row.update(_values(params, quality))
        row["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - a failing job never stops the others: it is reported
        row["message"] = _one_line(exc)
    row["seconds"] = time.perf_counter() - t0
    return row


def _estimate_job(job, out, options):
    """``reflectfit estimate`` for one job (the same calls as :mod:`reflectfit.commands.estimate`: one reflectance,
    or a reflectance texture when the object has UVs and the evidence says its body colour varies)."""
    from .pipeline.estimate import load_inputs
    from .pipeline.regions import read_mask
    from .pipeline.uniform_or_textured import estimate_object, write_object_outputs
    from .sensors import load_camera

    camera = load_camera(job.camera)
    captures, scenes = load_inputs(job.captures, job.scenes, camera)
    mask = None
    if job.mask:
        mask = read_mask(job.mask, (scenes[0].width, scenes[0].height))
        if any((s.width, s.height) != (scenes[0].width, scenes[0].height) for s in scenes):
            raise InputError(f"{job.mask}: one mask for captures of different sizes")
    result = estimate_object(captures, scenes, camera, saturation=job.saturation, mask=mask, progress=False,
                             capture_names=list(job.captures), **options)
    files, quality = write_object_outputs(result, captures, camera, out)
    return result.params, quality


def _values(params, quality):
    """The parameter columns of a results row from :class:`~reflectfit.params.ModelParams` and the re-render
    relative RMSE per capture (``residual``: their mean)."""
    import numpy as np

    n = params.n if isinstance(params.n, (int, float)) else float(np.mean(params.n.values))
    q = [float(v) for v in quality if v is not None and math.isfinite(float(v))]
    return {"alpha": float(params.alpha), "beta": float(params.beta), "gamma": float(params.gamma), "n": float(n),
            "gamma_stderr": params.stderr.get("gamma"), "n_determined": bool(params.determined.get("n", False)),
            "residual": float(np.mean(q)) if q else None}


def _done_row(job, out_dir, previous):
    """The results row of a finished job (DIR/NAME/params.json readable), or ``None`` when it is not finished."""
    from .params import read_params

    path = Path(out_dir) / job.name / "params.json"
    if not path.is_file():
        return None
    try:
        params = read_params(path)
    except ReflectfitError:
        return None          # unreadable: not finished, run it again
    diag = params.extra.get("diagnostics", {}) if isinstance(params.extra, dict) else {}
    row = {"name": job.name, "status": "ok", "message": "skipped: finished in an earlier run (--force redoes it)"}
    row.update(_values(params, diag.get("rerender_relative_rmse") or []))
    old = previous.get(job.name, {})
    try:
        row["seconds"] = float(old.get("seconds"))
    except (TypeError, ValueError):
        row["seconds"] = None
    return row


def _read_previous(path):
    """Rows of an earlier results.csv by name (empty when there is none or it cannot be read)."""
    try:
        with open(path, newline="") as fh:
            return {r.get("name"): r for r in csv.DictReader(fh)}
    except (OSError, UnicodeDecodeError, csv.Error):
        return {}


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def write_results(path, rows):
    """Write DIR/results.csv (:data:`RESULT_COLUMNS`, one row per job), atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in RESULT_COLUMNS])


def summary_table(rows):
    """A plain-text table of the results (printed at the end of a batch)."""

    def num(v, spec):
        return "" if v is None or isinstance(v, bool) or not math.isfinite(float(v)) else format(float(v), spec)

    head = ("job", "status", "seconds", "gamma (rad)", "n", "residual", "message")
    body = []
    for r in rows:
        n = num(r.get("n"), ".4g")
        if n and not r.get("n_determined"):
            n += "*"
        body.append((r["name"], r["status"], num(r.get("seconds"), ".1f"), num(r.get("gamma"), ".4g"), n,
                     num(r.get("residual"), ".3g"), (r.get("message") or "")[:70]))
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*head).rstrip(), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*b).rstrip() for b in body]
    ok = sum(r["status"] == "ok" for r in rows)
    skipped = sum(r["status"] == "ok" and (r.get("message") or "").startswith("skipped") for r in rows)
    note = "; * n not determined (assumed)" if any(b[4].endswith("*") for b in body) else ""
    lines.append(f"{len(rows)} job(s): {ok} ok ({skipped} skipped, finished earlier), {len(rows) - ok} failed{note}")
    return "\n".join(lines)


def _import_ray(local):
    if local:
        # a private local instance needs no token (TOOLCHAIN.md); Ray reads this when it is imported
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    try:
        import ray
        import tqdm  # noqa: F401
    except ImportError:
        raise InputError(RAY_HELP) from None
    return ray


def run_batch(jobs_csv, out_dir, *, workers=None, address=None, force=False, stream=None, options=None):
    """Run every job of JOBS.csv on Ray and write DIR/results.csv (SPEC §8).

    Parameters
    ----------
    jobs_csv : str or Path
        The jobs file (see the module docstring).
    out_dir : str or Path
        Output folder DIR (created if needed).
    workers : int, optional
        Local instance: number of jobs run at once (default: the CPUs). Cluster: most jobs in flight.
    address : str, optional
        Address of an existing Ray cluster (``ray.init(address=...)``); ``None``: a local instance.
    force : bool
        Redo jobs whose DIR/NAME/params.json exists (otherwise they are skipped).
    stream : file, optional
        Where progress goes (default stderr).
    options : dict, optional
        Further keyword arguments of :func:`reflectfit.pipeline.estimate.estimate` for every job (the command
        line uses the defaults).

    Returns
    -------
    list of dict
        One results row per job, in the order of JOBS.csv.
    """
    import logging

    stream = stream or sys.stderr
    jobs = read_jobs(jobs_csv)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: --out must be a directory")
    local = not address
    ray = _import_ray(local)
    from tqdm import tqdm

    import mitsuba as mi

    from ._variant import ensure_variant

    ensure_variant()              # an unusable variant is bad input of the batch: one line, before Ray starts

    ensure_out_dir(out)
    results_path = out / "results.csv"
    previous = _read_previous(results_path)
    rows = {}
    pending = []
    for job in jobs:
        done = None if force else _done_row(job, out, previous)
        if done is not None:
            rows[job.name] = done
        else:
            pending.append(job)

    def ordered():
        return [rows[j.name] for j in jobs if j.name in rows]

    cpus = os.cpu_count() or 1
    n_workers = int(workers) if workers else cpus
    if n_workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(pending), unit="job", desc="reflectfit batch",
               file=stream, dynamic_ncols=True, disable=not (hasattr(stream, "isatty") and stream.isatty()))
    failed = 0
    bar.set_postfix(failed=failed)
    if not pending:
        bar.close()
        write_results(results_path, ordered())
        return ordered()
    init = dict(include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    try:
        if local:
            ray.init(address="local", num_cpus=n_workers, **init)
        else:
            ray.init(address=address, **init)
    except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError …
        bar.close()
        where = f"cannot connect to the Ray cluster at {address}" if address else "cannot start a local Ray instance"
        raise ReflectfitError(f"{where} ({' '.join(str(exc).split())[:200]})") from None
    try:
        threads = max(1, cpus // n_workers) if local else 1
        task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        variant = mi.variant()
        limit = n_workers if (local or workers) else len(pending)
        queue = list(pending)
        running = {}

        def submit():
            while queue and len(running) < limit:
                job = queue.pop(0)
                running[task.remote(job, str(out), threads=threads, variant=variant, options=options)] = job

        submit()
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            job = running.pop(ready[0])
            try:
                row = ray.get(ready[0])
            except Exception as exc:  # noqa: BLE001 - the worker process died (crash, out of memory)
                row = {"name": job.name, "status": "error", "seconds": None,
                       "message": f"the Ray task failed: {' '.join(str(exc).split())[:300]}"}
            rows[job.name] = row
            failed += row["status"] != "ok"
            write_results(results_path, ordered())
            bar.write(f"reflectfit batch: [{len(rows)}/{len(jobs)}, {failed} failed] {job.name}: {row['status']}"
                      + (f" ({row['seconds']:.1f} s)" if row.get("seconds") is not None else "")
                      + (f": {row['message']}" if row["status"] != "ok" else ""), file=stream)
            bar.set_postfix(failed=failed)
            bar.update(1)
            submit()
    finally:
        bar.close()
        ray.shutdown()
    final = ordered()
    write_results(results_path, final)
    return final
