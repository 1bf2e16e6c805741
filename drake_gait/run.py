"""Simulates one scenario and writes what docs/design.md §6 promises: metrics.json, log.npz,
recording.html and the figures.

A run never loses its outputs: it stops early when the object is dropped, on Ctrl-C or
SIGTERM, or when the simulation raises, and in every case writes what it has up to that moment.
Every file is written atomically (a temporary file in the same directory, then a rename), and
metrics.json last, so a run killed outright leaves either no metrics.json or a complete one.
"""

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from drake_gait.diagram import LOG_PERIOD, Handles, build_diagram
from drake_gait.hand import HandModel
from drake_gait.metrics import (
    DROP_NO_CONTACT_TIME,
    DROP_PEDESTAL_TIME,
    DROP_REASONS,
    compute_metrics,
    drop_time,
    goal_metrics,
    json_safe,
    measured_quality,
)
from drake_gait.plots import plot_run
from drake_gait.scenario import Scenario

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT, EXIT_DROPPED = 0, 1, 2, 3
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""The shell's convention for a process stopped by a signal: 128 + its number."""
CHUNK = 0.1
"""Simulated seconds between progress updates and drop checks."""
FIGURES = ("pose_error.png", "quality.png", "contact.png", "grasp.png")
OUTPUTS = ("metrics.json", "log.npz", "recording.html", *FIGURES, "motion.png", "error.log",
           "scenario.yaml", "disturbance.png", "report.md")
"""Every file a run may write into its output directory."""
FAULT_EPISODE_GAP = 0.01
"""Counter increases closer together than this (s) are one fault episode in metrics.json."""
MAX_FAULT_EPISODES = 200
"""metrics.json lists at most this many fault episodes (the totals always count them all)."""
MAX_FAULT_LINES = 20
"""At most this many fault episodes are reported on the progress stream."""
FAULT_MEANING = {
    "lp_failures": "LP (8) failed or saw a non-finite input; the gaiting finger ramps to rest",
    "qp_failures": "force QP (12) failed or saw a non-finite input; previous forces kept",
    "analyzer_faults": "non-finite input to the quality analyzer; previous mode kept",
}


class Stop(KeyboardInterrupt):
    """Raised by a second Ctrl-C/SIGTERM: stop now, even inside a simulator step (and by a
    sweep's SIGTERM). Not an Exception, so that no ``except Exception`` on the way swallows it;
    ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _Signals:
    """Ctrl-C and SIGTERM handling for one run.

    The first signal only records itself: the simulator's monitor ends the current step and
    the run writes its outputs. A second one while simulating raises :class:`Stop` at once
    (a step that hangs). While the outputs are being written, signals are only recorded, so
    that the files are complete. Handlers can only be installed from the main thread; from any
    other thread the run keeps the process's handlers.
    """

    def __init__(self):
        self.received: int | None = None
        self._writing = False
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in EXIT_SIGNAL:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        return False

    def _handle(self, signum, frame):
        first = self.received is None
        if first:
            self.received = signum
        if not first and not self._writing:
            raise Stop(signum)

    @contextlib.contextmanager
    def deferred(self):
        self._writing = True
        try:
            yield
        finally:
            self._writing = False


class _Monitor:
    """The simulator's monitor, called after every step: records when each fault counter of
    the controller increased, and ends the simulation once a signal has arrived."""

    def __init__(self, handles: Handles, root, signals: _Signals, progress):
        self._diagram = handles.diagram
        self._signals = signals
        self._progress = progress
        self._counters = [
            (name, system.GetOutputPort(port), system.GetMyContextFromRoot(root))
            for name, (system, port) in handles.counters.items()
        ]
        self.totals = {name: 0 for name, _, _ in self._counters}
        self.episodes: list[dict] = []
        self.truncated = False
        self._open: dict[str, dict] = {}
        self._t_step_start = root.get_time()

    def __call__(self, root) -> EventStatus:
        # A counter that moved in this step moved in the update at the step's start time,
        # the control tick whose computation failed.
        t_tick = self._t_step_start
        self._t_step_start = root.get_time()
        for name, port, context in self._counters:
            count = int(port.Eval(context)[0])
            if count > self.totals[name]:
                self._record(name, t_tick, count - self.totals[name], count)
                self.totals[name] = count
        if self._signals.received is not None:
            return EventStatus.ReachedTermination(self._diagram, "interrupted by a signal")
        return EventStatus.Succeeded()

    def _record(self, name: str, t: float, added: int, total: int) -> None:
        t = round(t, 6)  # ticks are whole microseconds; drop the float noise of the sum
        episode = self._open.get(name)
        if episode is not None and t - episode["t_end"] <= FAULT_EPISODE_GAP + 1e-9:
            episode.update(t_end=t, count=episode["count"] + added, total=total)
            return
        if len(self.episodes) >= MAX_FAULT_EPISODES:
            self.truncated = True
            self._open.pop(name, None)
            return
        episode = {"t": t, "t_end": t, "what": name, "count": added, "total": total}
        self.episodes.append(episode)
        self._open[name] = episode
        if self._progress and len(self.episodes) <= MAX_FAULT_LINES:
            more = " (further faults: see metrics.json)" if len(
                self.episodes) == MAX_FAULT_LINES else ""
            self._progress.write(f"\r  fault at t = {t:.3f} s: {name}: "
                                 f"{FAULT_MEANING.get(name, 'counted')}{more}\n")
            self._progress.flush()


def start_meshcat(port: int | None = None, host: str = "localhost") -> Meshcat:
    """A Meshcat server on ``host`` (localhost unless asked otherwise: MeshcatParams listens on
    all interfaces by default), its camera framed on the hand; the grid is hidden because it
    would cut the object."""
    meshcat = Meshcat(MeshcatParams(host=host, port=port))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose([0.22, -0.30, 0.20], [0.0, 0.0, 0.01])
    return meshcat


def run_scenario(scenario: Scenario, out: Path, meshcat: Meshcat | None = None,
                 record: bool = True, progress=sys.stderr) -> tuple[dict, int]:
    """Runs ``scenario`` and writes its outputs into ``out``; returns its metrics and the exit
    code: 0 held to the end, 3 dropped (or the simulation raised), 130/143 stopped by
    Ctrl-C/SIGTERM. Every case writes every output up to the moment the run stopped.

    Raises ValueError when the world cannot be built for this scenario (bad input), before
    anything is written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    wall_start = time.perf_counter()
    # The resolved scenario (every default and override), so a run can be redone and reported.
    text = yaml_dump_typed(scenario)
    atomic_write(out / "scenario.yaml", lambda f: f.write(text.encode()))
    with _Signals() as signals:
        recording_error = None
        if meshcat is None and record:
            try:
                meshcat = start_meshcat()
            except RuntimeError as e:  # no free port: run anyway, without the recording
                recording_error = "cannot start Meshcat: " + " ".join(str(e).split())
                record = False
        handles = build_diagram(scenario, meshcat)
        simulator = Simulator(handles.diagram)
        root = simulator.get_mutable_context()
        plant_context = handles.world.plant.GetMyMutableContextFromRoot(root)
        handles.world.set_initial_state(plant_context)
        monitor = _Monitor(handles, root, signals, progress)
        simulator.set_monitor(monitor)
        stopped, error = "completed", None
        try:
            simulator.Initialize()
            if record and handles.visualizer is not None:
                handles.visualizer.StartRecording()
            if _advance(simulator, handles, scenario.task, wall_start, progress, signals):
                stopped = "dropped"
        except Stop:
            pass
        except KeyboardInterrupt:  # raised by other code, or Python's own SIGINT handler
            signals.received = signals.received or signal.SIGINT
        except Exception as e:  # the simulation or a controller raised: keep what we have
            stopped = "error"
            error = (f"{type(e).__name__} at t = {root.get_time():.3f} s: "
                     + " ".join(str(e).split())[:500], traceback.format_exc())
        if signals.received is not None:
            stopped = signal.Signals(signals.received).name
        if progress and progress.isatty():
            progress.write("\n")

        with signals.deferred():
            return _finish(scenario, out, handles, root, monitor, meshcat if record else None,
                           wall_start, stopped, error, recording_error)


def _finish(scenario, out, handles, root, monitor, meshcat, wall_start, stopped, error,
            recording_error) -> tuple[dict, int]:
    log = collect_log(handles, root)
    wall = time.perf_counter() - wall_start
    # After the wall time: measuring Q afterwards (~0.4 ms a sample) is not the simulation's.
    log["quality_measured"] = measured_quality(log, HandModel(), scenario.controller.quality)
    counts = {name: int(system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(root))[0])
              for name, (system, port) in handles.counters.items()}
    metrics = compute_metrics(
        log, scenario.task.lift_duration, handles.world.pedestal_clearance, wall,
        handles.timer.summary() if handles.timer else None,
        counts.get("lp_failures", 0) + counts.get("qp_failures", 0))
    metrics.update(counts)
    task = scenario.task
    if task.goals:
        metrics.update(goal_metrics(log["t"], log["object_pose"], task.goals,
                                    task.goal_tolerance, task.goal_dwell))
    if handles.timer:
        metrics["sensing_tick_ms"] = handles.timer.sensing_summary()
    metrics["faults"] = monitor.episodes
    if monitor.truncated:
        metrics["faults_truncated"] = True
    metrics["stopped"] = stopped
    metrics["duration_s"] = scenario.task.duration
    if error is not None:
        metrics["error"] = error[0]
    if recording_error is not None:
        metrics["output_errors"] = {"recording.html": recording_error}
    failed = write_outputs(out, log, metrics, handles, meshcat,
                           error[1] if error is not None else None)
    if recording_error is not None:
        failed["recording.html"] = recording_error
    for name, message in failed.items():
        sys.stderr.write(f"drake-gait: could not write {out / name}: {message}\n")
    if stopped in ("SIGINT", "SIGTERM"):
        return metrics, EXIT_SIGNAL[signal.Signals[stopped]]
    if metrics["dropped"] or error is not None:
        return metrics, EXIT_DROPPED
    return metrics, EXIT_ERROR if failed else EXIT_OK


def _advance(simulator, handles: Handles, task, wall_start, progress,
             signals: _Signals) -> bool:
    """Advances in chunks to ``task.duration``, showing progress; returns True when it stopped
    because the object was dropped (the same test as the metrics', on the log so far), False at
    the end or once a signal ended a step early."""
    plant = handles.world.plant
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(root)
    z0 = handles.world.X_WO0.translation()[2]
    duration = task.duration
    # Enough log to see a whole stretch of a timed drop rule that ends in this chunk.
    window = max(DROP_NO_CONTACT_TIME, DROP_PEDESTAL_TIME) + CHUNK + 2 * LOG_PERIOD
    if progress:
        progress.write(f"  simulating {duration:.1f} s\n")
        progress.flush()
    t, chunks = root.get_time(), 0
    while t < duration - 1e-9 and signals.received is None:
        # Chunk ends on the grid k * CHUNK, and exactly at the duration: summed chunks would
        # stop a rounding error short of it and miss the last logged sample.
        chunks += 1
        end = chunks * CHUNK
        simulator.AdvanceTo(duration if end > duration - 1e-9 else end)
        t = root.get_time()
        z = plant.EvalBodyPoseInWorld(plant_context, handles.world.object_body).translation()[2]
        # On a terminal one line updates in place; in a log, a line every 5 simulated seconds.
        tty = progress and progress.isatty()
        if progress and (tty or _crossed(t, 5.0) or t >= duration - 1e-9):
            wall = time.perf_counter() - wall_start
            progress.write(f"{chr(13) if tty else ''}  t = {t:6.1f} / {duration:.1f} s   "
                           f"wall {wall:6.1f} s   object z {1e3 * (z - z0):+6.1f} mm"
                           f"{'' if tty else chr(10)}")
            progress.flush()
        dropped_at, reason = _recent_drop(handles, root, t - window, task.lift_duration)
        if dropped_at is not None:
            if progress:
                progress.write(f"\n  object dropped at t = {dropped_at:.2f} s (it "
                               f"{DROP_REASONS[reason]}); stopping\n")
            return True
    if signals.received is not None and progress:
        progress.write(f"\n  {signal.Signals(signals.received).name} at t = {t:.2f} s; "
                       "writing the outputs so far\n")
    return False


def _recent_drop(handles: Handles, root, since: float, lift_duration: float):
    """metrics.drop_time over the logged samples from ``since`` on."""
    loggers = handles.loggers
    t = loggers["state"].FindLog(root).sample_times()
    first = int(np.searchsorted(t, since))
    t = t[first:]
    if len(t) == 0:
        return None, None
    pose = _object_pose(handles.world, loggers["state"].FindLog(root).data()[:, first:].T)
    n = len(t)
    desired = loggers["object_pose_desired"].FindLog(root).data()[:, first:first + n].T
    force = loggers["normal_force"].FindLog(root).data()[:, first:first + n].T
    n = min(n, len(desired), len(force))
    return drop_time(t[:n], pose[:n], desired[:n], force[:n], lift_duration,
                     handles.world.pedestal_clearance)


def _object_pose(world, x: np.ndarray) -> np.ndarray:
    """The object's poses (N, 7) [x, y, z, qw, qx, qy, qz] in W from logged plant states
    (N, nx): a free body's positions are [qw, qx, qy, qz, x, y, z]."""
    i0 = world.object_body.floating_positions_start()
    return np.hstack([x[:, i0 + 4:i0 + 7], x[:, i0:i0 + 4]])


def _crossed(t: float, every: float) -> bool:
    """Whether the chunk ending at t crossed a multiple of ``every``."""
    return int(t / every + 1e-9) != int((t - CHUNK) / every + 1e-9)


def collect_log(handles: Handles, root) -> dict:
    """The log.npz arrays of docs/design.md §6, from the loggers (and ``p_TC`` (N, 12), the tactile
    contact locations; the run adds ``quality_measured`` computed from them)."""
    plant, world = handles.world.plant, handles.world
    state = handles.loggers["state"].FindLog(root)
    t = state.sample_times()
    x = state.data().T
    n = len(t)
    nq = plant.num_positions()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(world.hand)]
    hand_q = [j.position_start() for j in joints if j.num_positions() == 1]
    hand_v = [nq + j.velocity_start() for j in joints if j.num_velocities() == 1]

    def logged(name, width, fill=np.nan):
        if name not in handles.loggers:
            return np.full((n, width), fill)
        data = handles.loggers[name].FindLog(root).data().T[:n]
        return np.vstack([data, np.full((n - len(data), width), fill)])

    return {
        "t": t,
        "object_pose": _object_pose(world, x),
        "object_pose_desired": logged("object_pose_desired", 7),
        "q": x[:, hand_q],
        "v": x[:, hand_v],
        "tau": logged("tau", 12),
        "normal_force": logged("normal_force", 4),
        "p_TC": logged("p_TC", 12),
        "breaking_finger": logged("breaking_finger", 1, -1)[:, 0].astype(int),
        "quality": logged("quality", 3),
        "quality_rate": logged("quality_rate", 1)[:, 0],
    }


def atomic_write(path: Path, write) -> None:
    """Calls ``write(f)`` on a binary file beside ``path``, syncs it and renames it onto
    ``path``: a reader (or a run killed meanwhile) sees the old file or the new one, never a
    part of one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_outputs(out: Path, log: dict, metrics: dict, handles: Handles,
                  meshcat: Meshcat | None, error_log: str | None = None) -> dict[str, str]:
    """Writes log.npz, the figures, recording.html (with a ``meshcat``), error.log (with an
    ``error_log``) and, last, metrics.json, each atomically. One output that fails does not
    stop the others; returns {file name: why} for those that failed (also listed in
    metrics.json under "output_errors")."""
    failed = {}

    def attempt(name, write):
        try:
            write()
        except Exception as e:
            failed[name] = " ".join(f"{type(e).__name__}: {e}".split())

    attempt("log.npz", lambda: atomic_write(
        out / "log.npz", lambda f: np.savez_compressed(f, **log)))
    attempt("figures", lambda: _write_figures(out, log))
    if meshcat is not None and handles.visualizer is not None:
        def recording():
            handles.visualizer.StopRecording()
            handles.visualizer.PublishRecording()
            html = meshcat.StaticHtml()
            atomic_write(out / "recording.html", lambda f: f.write(html.encode()))
        attempt("recording.html", recording)
    if error_log is not None:
        attempt("error.log", lambda: atomic_write(
            out / "error.log", lambda f: f.write(error_log.encode())))
    if failed:
        metrics["output_errors"] = {**metrics.get("output_errors", {}), **failed}
    text = json.dumps(json_safe(metrics), indent=2, allow_nan=False) + "\n"
    attempt("metrics.json", lambda: atomic_write(
        out / "metrics.json", lambda f: f.write(text.encode())))
    return failed


def _write_figures(out: Path, log: dict) -> None:
    """The figures, drawn into a scratch directory beside them and renamed into place."""
    hand = HandModel()
    scratch = Path(tempfile.mkdtemp(prefix=".figures.", dir=out))
    try:
        for path in plot_run(log, scratch, hand):
            os.replace(path, out / path.name)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
