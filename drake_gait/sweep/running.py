"""Running a sweep: its directory (a sweep resumed, or refused over another's), one trial as a
``drake-gait run`` process on a dask worker and the row it makes, and the trials on dask (a
local cluster or a scheduler's), with their progress on stderr."""

import contextlib
import hashlib
import json
import logging
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from drake_gait.run import EXIT_BAD_INPUT, EXIT_DROPPED, EXIT_OK, EXIT_SIGNAL, Stop, atomic_write
from drake_gait.sweep.results import (
    METRIC_COLUMNS,
    append_result,
    columns,
    read_results,
    write_results,
)
from drake_gait.sweep.spec import SweepError, SweepSpec, Trial, _flow

TERMINATE_GRACE = 15.0
"""Seconds a timed-out run gets, after SIGTERM, to write its outputs before it is killed."""


# ---------------------------------------------------------------------------------------------
# One trial (on a worker).


_RUNNING: dict[int, subprocess.Popen] = {}
"""On a worker: the trial processes it runs now, by pid (for :func:`stop_trials`)."""


def stop_trials() -> None:
    """Sends SIGTERM to every trial process of this worker. The client runs it on every worker
    (``Client.run``) when the sweep is interrupted: a trial then writes its outputs so far and
    exits at once, instead of running on after the sweep has stopped."""
    procs = list(_RUNNING.values())
    for proc in procs:
        with contextlib.suppress(OSError):
            proc.terminate()
    return len(procs)


def run_trial(base: str, overrides: list[str], run_dir: str, timeout: float) -> dict:
    """Runs one trial as a ``drake-gait run`` process into ``run_dir`` (its output, stdout and
    stderr, into ``run_dir/run.log``) and returns what happened: exit code (None when it timed
    out), wall time, metrics.json (None when there is none) and the log's last lines.

    A run past ``timeout`` wall seconds gets SIGTERM, on which it writes its outputs so far,
    and is killed if it has not stopped TERMINATE_GRACE seconds later.
    """
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics_path = out / "metrics.json"
    metrics_path.unlink(missing_ok=True)  # never mistake an earlier attempt's for this one's
    cmd = [sys.executable, "-m", "drake_gait.cli", "run", base, "--out", str(out),
           "--no-recording", "--force"]
    for item in overrides:
        cmd += ["--set", item]
    start = time.perf_counter()
    code, timed_out = None, False
    with open(out / "run.log", "wb") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        _RUNNING[proc.pid] = proc
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            proc.terminate()
            try:
                proc.wait(timeout=TERMINATE_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        finally:
            _RUNNING.pop(proc.pid, None)
            if proc.poll() is None:  # this worker is being stopped: take the run with it
                proc.kill()
                proc.wait()
    wall = time.perf_counter() - start
    metrics = None
    with contextlib.suppress(OSError, ValueError):
        metrics = json.loads(metrics_path.read_text())
    tail = (out / "run.log").read_bytes()[-4000:].decode("utf-8", "replace").splitlines()
    return {"exit_code": code, "timed_out": timed_out, "wall_time_s": wall, "metrics": metrics,
            "log_tail": tail[-20:]}


def classify(outcome: dict, timeout: float, success_rotation: float,
             success_position_error: float,
             success_orientation_error: float | None = None) -> tuple[str, bool, str]:
    """(status, success, reason) of a trial from what :func:`run_trial` returned (or
    ``{"error": ...}`` when the task itself failed on its worker).

    ok: the run finished (held or dropped) and wrote its metrics. failed: it timed out, was
    stopped by a signal, crashed, failed inside the simulation, exited with a code a run does
    not give, or wrote no metrics.json. A failed trial is never a success; a trial that ran is a
    success when it was not dropped, turned the object at least ``success_rotation`` (0: not
    judged, as yaw goals may end short of where they began), kept
    it within ``success_position_error`` of its desired position after the lift and, unless
    ``success_orientation_error`` is None, tracked the motion: reached every one of its yaw
    goals when it had some, else kept within that of its desired orientation after the lift.
    """
    if "error" in outcome:
        return "failed", False, f"worker error: {outcome['error']}"
    code, m = outcome["exit_code"], outcome["metrics"]
    if outcome["timed_out"]:
        return "failed", False, f"timed out after {timeout:g} s"
    if code is not None and code < 0:
        return "failed", False, f"killed by {_signal_name(-code)}"
    if code in EXIT_SIGNAL.values():
        name = {v: k.name for k, v in EXIT_SIGNAL.items()}[code]
        return "failed", False, f"interrupted ({name})"
    if code == EXIT_BAD_INPUT:
        return "failed", False, f"bad input: {_last_message(outcome['log_tail'])}"
    if code not in (EXIT_OK, EXIT_DROPPED):
        return "failed", False, f"exit code {code}: {_last_message(outcome['log_tail'])}"
    if m is None:
        return "failed", False, f"no metrics.json (exit code {code})"
    if m.get("stopped") == "error":
        return "failed", False, f"simulation failed: {m.get('error', 'see error.log')}"
    for key in ("rotation_rad", "max_position_error_m"):
        if m.get(key) is None:
            return "failed", False, f"metrics.json has no {key}"
    if m["dropped"]:
        at = m.get("drop_time_s")
        when = f" at {at:.2f} s" if at is not None else ""
        why = f" ({m['drop_reason']})" if m.get("drop_reason") else ""
        return "ok", False, f"dropped{when}{why}"
    if success_rotation > 0 and m["rotation_rad"] < success_rotation:
        return "ok", False, (f"rotation {m['rotation_rad']:.2f} rad < "
                             f"{success_rotation:.2f} rad")
    if m["max_position_error_m"] > success_position_error:
        return "ok", False, (f"position error {1e3 * m['max_position_error_m']:.1f} mm > "
                             f"{1e3 * success_position_error:.1f} mm")
    if success_orientation_error is None:
        return "ok", True, ""
    if m.get("goals_total"):
        if m["goals_reached"] < m["goals_total"]:
            return "ok", False, f"goals reached: {m['goals_reached']} of {m['goals_total']}"
        return "ok", True, ""
    error = m.get("max_orientation_error_rad")
    if error is None:
        return "failed", False, "metrics.json has no max_orientation_error_rad"
    if error > success_orientation_error:
        return "ok", False, (f"orientation error {error:.3f} rad > "
                             f"{success_orientation_error:.3f} rad")
    return "ok", True, ""


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _last_message(lines: list[str]) -> str:
    """The run's own one-line complaint (``drake-gait: ...``), else the log's last line (a
    traceback ends with the exception)."""
    lines = [line.strip() for line in lines if line.strip()]
    for line in reversed(lines):
        if line.startswith("drake-gait:"):
            return line.removeprefix("drake-gait:").strip()
    return lines[-1][:300] if lines else "no output"


def make_row(spec: SweepSpec, trial: Trial, outcome: dict) -> dict:
    """The results.csv row of one trial (strings, as csv writes them)."""
    status, success, reason = classify(outcome, spec.timeout, spec.success_rotation,
                                       spec.success_position_error,
                                       spec.success_orientation_error)
    m = outcome.get("metrics") or {}
    row = {"trial": trial.id, "status": status, "reason": reason, "success": success}
    for name, value in trial.values.items():
        row[name] = _flow(value) if isinstance(value, (list, dict)) else value
    for key in METRIC_COLUMNS:
        row[key] = m.get(key)
    row["exit_code"] = outcome.get("exit_code")
    row["wall_time_s"] = None if outcome.get("wall_time_s") is None else round(
        outcome["wall_time_s"], 2)
    row["run_dir"] = f"trials/{trial.id}"
    return {k: "" if v is None else str(v) for k, v in row.items()}


# ---------------------------------------------------------------------------------------------
# The sweep directory.


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def prepare_dir(out: Path, spec: SweepSpec, trials: list[Trial], force: bool) -> list[dict]:
    """Makes ``out`` ready for the sweep and returns the rows already done there.

    A directory of this same sweep (same spec and base scenario, by their SHA-256 in
    sweep.json) is resumed, its sessions kept (:func:`record_session`); one of another sweep is
    refused unless ``force``, which discards its results, report and trial directories. A
    directory that holds anything else is only written into with ``force``.
    """
    meta_path, results = out / "sweep.json", out / "results.csv"
    base_bytes = spec.base.read_bytes()
    meta = {"spec": str(spec.path), "spec_sha256": _sha256(spec.text.encode()),
            "base": str(spec.base), "base_sha256": _sha256(base_bytes),
            "trials": spec.trials, "spec_text": spec.text,
            "trial_overrides": {t.id: t.overrides for t in trials}}
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a directory")
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except (OSError, ValueError) as e:
            raise SweepError(f"{meta_path}: cannot read ({e}); pass --force to start "
                             "afresh") from None
        changed = [what for what, key in (("spec", "spec_sha256"),
                                          ("base scenario", "base_sha256"))
                   if old.get(key) != meta[key]]
        if changed and not force:
            raise SweepError(
                f"--out {out}: holds a sweep of a different {' and '.join(changed)} "
                f"({old.get('spec')}); pass --force to discard it, or choose another --out")
        if changed:
            for name in ("results.csv", "sweep.json", "report.md", "heatmap.png"):
                (out / name).unlink(missing_ok=True)
            shutil.rmtree(out / "trials", ignore_errors=True)
        else:
            meta["sessions"] = old.get("sessions", [])
    elif out.is_dir() and any(out.iterdir()) and not force:
        raise SweepError(f"--out {out}: is not empty and holds no sweep; pass --force to "
                         "write into it")
    elif force and results.exists():
        results.unlink()
    try:
        (out / "trials").mkdir(parents=True, exist_ok=True)
        _write_meta(meta_path, meta)
    except OSError as e:
        raise SweepError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    header = columns(spec)
    rows, extra = read_results(results, header, {t.id for t in trials})
    if extra or not results.exists():
        write_results(results, header, rows)  # a cut-off last line would garble the next row
    return rows


def _write_meta(path: Path, meta: dict) -> None:
    atomic_write(path, lambda f: f.write((json.dumps(meta, indent=1) + "\n").encode()))


def record_session(out: Path, trials: int, elapsed_s: float, workers: int) -> None:
    """Adds one session of the sweep (a run of the command that finished trials) to
    sweep.json's ``sessions``: how many trials it finished, in how many wall seconds from its
    first trial submitted to its last finished, on how many workers (dask worker threads: the
    trials that run at once, the most seen). The report's throughput is drawn from them."""
    path = out / "sweep.json"
    meta = json.loads(path.read_text())
    meta.setdefault("sessions", []).append(
        {"trials": trials, "elapsed_s": round(elapsed_s, 1), "workers": workers})
    _write_meta(path, meta)


# ---------------------------------------------------------------------------------------------
# Running the sweep.


class _Progress:
    """Trials done/total, successes, failures and an ETA on stderr: one line updated in place
    on a terminal, a line per trial in a log."""

    def __init__(self, stream, total: int, done: int, successes: int, failures: int):
        self.stream, self.total = stream, total
        self.done, self.successes, self.failures = done, successes, failures
        self._start_done, self._start = done, time.perf_counter()

    def update(self, row: dict | None = None) -> None:
        if row is not None:
            self.done += 1
            self.successes += row["success"] == "True"
            self.failures += row["status"] == "failed"
        elapsed = time.perf_counter() - self._start
        ran = self.done - self._start_done
        eta = "—" if not ran else _duration(elapsed / ran * (self.total - self.done))
        line = (f"  sweep: {self.done}/{self.total} trials, {self.successes} successes, "
                f"{self.failures} failed, {_duration(elapsed)} elapsed, ETA {eta}")
        if row is not None and row["status"] == "failed":
            line += f"  (trial {row['trial']}: {row['reason']})"
        tty = self.stream.isatty()
        self.stream.write(f"\r{line}\033[K" if tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream.isatty():
            self.stream.write("\n")


@contextlib.contextmanager
def _handling(signum: int, handler):
    """``handler`` for ``signum`` while the block runs, the previous one restored after.
    Handlers can only be installed from the main thread; from any other the block runs with
    the process's own."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signum, handler)
    try:
        yield
    finally:
        signal.signal(signum, previous)


def _interrupt(signum, frame):
    """SIGTERM (``kill``'s, a batch system's stop) interrupts the sweep as Ctrl-C does, so
    that it stops its trials and keeps its rows either way: Python's default would end it at
    once and leave its trials running."""
    raise Stop(signum)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run_sweep(spec: SweepSpec, trials: list[Trial], out: Path, done: list[dict],
              scheduler: str | None, workers: int, progress) -> list[dict]:
    """Runs the trials not in ``done`` on dask (a LocalCluster of ``workers`` one-thread
    processes, or the scheduler at ``scheduler``) and appends each one's row to results.csv as
    it finishes; returns every row. A KeyboardInterrupt cancels what has not finished and
    propagates, with the rows so far in results.csv. Either way the session is recorded in
    sweep.json (:func:`record_session`) if it finished a trial."""
    from dask.distributed import Client, LocalCluster, as_completed

    header, path = columns(spec), out / "results.csv"
    finished = {row["trial"] for row in done}
    todo = [t for t in trials if t.id not in finished]
    rows = list(done)
    bar = _Progress(progress, len(trials), len(done),
                    sum(r["success"] == "True" for r in done),
                    sum(r["status"] == "failed" for r in done))
    if not todo:
        progress.write(f"  sweep: all {len(trials)} trials are already in {path}\n")
        return rows
    base, root = str(spec.base.resolve()), out.resolve() / "trials"
    with contextlib.ExitStack() as stack:
        if scheduler:
            client = stack.enter_context(Client(scheduler))
        else:
            # One thread per worker process: each trial is a CPU-bound process of its own. The
            # workers ignore Ctrl-C (the terminal sends it to the whole process group), so
            # that on an interrupt they stay up to stop their trials and close quietly.
            # Processes started meanwhile inherit that (a trial's run installs its own
            # handler, so Ctrl-C still reaches it).
            with _handling(signal.SIGINT, signal.SIG_IGN):
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    # Its dashboard on a free port: two sweeps at once must not collide.
                    dashboard_address=":0", silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
        where = scheduler or f"a local cluster of {workers} workers"
        progress.write(f"  sweep: {len(todo)} trials to run on {where} "
                       f"({len(done)} already in {path})\n")
        bar.update()
        futures, workers, start = {}, 0, time.perf_counter()
        for trial in todo:
            future = client.submit(run_trial, base, trial.overrides, str(root / trial.id),
                                   spec.timeout, pure=False)
            futures[future] = trial
        try:
            for future in as_completed(futures):
                trial = futures.pop(future)
                try:
                    outcome = future.result()
                except Exception as e:  # the task failed on its worker (or the worker died)
                    outcome = {"error": " ".join(f"{type(e).__name__}: {e}".split())[:300]}
                row = make_row(spec, trial, outcome)
                append_result(path, header, row)
                rows.append(row)
                bar.update(row)
                # A scheduler's workers may come and go; count its threads as trials end.
                workers = max(workers, sum(client.nthreads().values()))
        except KeyboardInterrupt:
            client.cancel(list(futures))
            with contextlib.suppress(Exception):
                client.run(stop_trials)
            raise
        finally:
            bar.close()
            if len(rows) > len(done):
                record_session(out, len(rows) - len(done), time.perf_counter() - start,
                               workers)
    return rows
