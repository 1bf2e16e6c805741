"""Simulates one scenario and writes what DESIGN §4 promises: metrics.json, log.npz,
recording.html and the figures."""

import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from drake_gait.diagram import Handles, build_diagram
from drake_gait.hand import HandModel
from drake_gait.metrics import DROP_HEIGHT, DROP_NO_CONTACT_TIME, compute_metrics
from drake_gait.plots import plot_run
from drake_gait.scenario import Scenario
from drake_gait.systems.tactile import CONTACT_THRESHOLD

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT, EXIT_DROPPED = 0, 1, 2, 3
CHUNK = 0.1
"""Simulated seconds between progress updates and drop checks."""


class _Stop(Exception):
    """Raised by the SIGTERM handler so a terminated run still writes its outputs."""


def start_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost only (MeshcatParams listens on all interfaces by default),
    its camera framed on the hand; the grid is hidden because it would cut the object."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=port))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose([0.22, -0.30, 0.20], [0.0, 0.0, 0.01])
    return meshcat


def run_scenario(scenario: Scenario, out: Path, meshcat: Meshcat | None = None,
                 record: bool = True, progress=sys.stderr,
                 controller: str = "paper") -> tuple[dict, int]:
    """Runs ``scenario``; returns its metrics and the exit code (0 held, 3 dropped)."""
    out.mkdir(parents=True, exist_ok=True)
    wall_start = time.perf_counter()
    if meshcat is None and record:
        meshcat = start_meshcat()
    handles = build_diagram(scenario, meshcat, controller)
    simulator = Simulator(handles.diagram)
    root = simulator.get_mutable_context()
    plant_context = handles.world.plant.GetMyMutableContextFromRoot(root)
    handles.world.set_initial_state(plant_context)
    simulator.Initialize()
    if record and handles.visualizer is not None:
        handles.visualizer.StartRecording()

    interrupted = None
    previous = signal.signal(signal.SIGTERM, _raise_stop)
    try:
        _advance(simulator, handles, scenario.task.duration, wall_start, progress)
    except KeyboardInterrupt:
        interrupted = 130
    except _Stop:
        interrupted = 143
    finally:
        signal.signal(signal.SIGTERM, previous)
    if progress and progress.isatty():
        progress.write("\n")

    log = collect_log(handles, root)
    wall = time.perf_counter() - wall_start
    counts = {name: int(system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(root))[0])
              for name, (system, port) in handles.counters.items()}
    metrics = compute_metrics(
        log, scenario.task.lift_duration, wall,
        handles.timer.summary() if handles.timer else None,
        counts.get("lp_failures", 0) + counts.get("qp_failures", 0))
    metrics.update(counts)
    write_outputs(out, log, metrics, handles, meshcat if record else None)
    if interrupted:
        return metrics, interrupted
    return metrics, EXIT_DROPPED if metrics["dropped"] else EXIT_OK


def _raise_stop(signum, frame):
    raise _Stop()


def _advance(simulator, handles: Handles, duration, wall_start, progress):
    """Advances in chunks, showing progress and stopping early once the object is dropped."""
    plant = handles.world.plant
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(root)
    tactile_context = handles.tactile.GetMyContextFromRoot(root)
    z0 = handles.world.X_WO0.translation()[2]
    untouched_since = None
    t = 0.0
    while t < duration - 1e-9:
        t = min(t + CHUNK, duration)
        simulator.AdvanceTo(t)
        z = plant.EvalBodyPoseInWorld(plant_context, handles.world.object_body).translation()[2]
        force = handles.tactile.GetOutputPort("normal_force").Eval(tactile_context)
        touched = np.any(force > CONTACT_THRESHOLD)
        untouched_since = None if touched else (t if untouched_since is None else untouched_since)
        # On a terminal one line updates in place; in a log, a line every 5 simulated seconds.
        tty = progress and progress.isatty()
        if progress and (tty or _crossed(t, 5.0) or t >= duration - 1e-9):
            wall = time.perf_counter() - wall_start
            progress.write(f"{chr(13) if tty else ''}  t = {t:6.1f} / {duration:.1f} s   "
                           f"wall {wall:6.1f} s   object z {1e3 * (z - z0):+6.1f} mm"
                           f"{'' if tty else chr(10)}")
            progress.flush()
        dropped = z < z0 - DROP_HEIGHT or (
            untouched_since is not None and t - untouched_since >= DROP_NO_CONTACT_TIME)
        if dropped:
            if progress:
                progress.write(f"\n  object dropped at t = {t:.2f} s; stopping")
            return


def _crossed(t: float, every: float) -> bool:
    """Whether the chunk ending at t crossed a multiple of ``every``."""
    return int(t / every + 1e-9) != int((t - CHUNK) / every + 1e-9)


def collect_log(handles: Handles, root) -> dict:
    """The log.npz arrays of DESIGN §4, from the loggers."""
    plant, world = handles.world.plant, handles.world
    state = handles.loggers["state"].FindLog(root)
    t = state.sample_times()
    x = state.data().T
    n = len(t)
    nq = plant.num_positions()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(world.hand)]
    hand_q = [j.position_start() for j in joints if j.num_positions() == 1]
    hand_v = [nq + j.velocity_start() for j in joints if j.num_velocities() == 1]
    i0 = world.object_body.floating_positions_start()
    quat, xyz = x[:, i0:i0 + 4], x[:, i0 + 4:i0 + 7]

    def logged(name, width, fill=np.nan):
        if name not in handles.loggers:
            return np.full((n, width), fill)
        data = handles.loggers[name].FindLog(root).data().T[:n]
        return np.vstack([data, np.full((n - len(data), width), fill)])

    return {
        "t": t,
        "object_pose": np.hstack([xyz, quat]),
        "object_pose_desired": logged("object_pose_desired", 7),
        "q": x[:, hand_q],
        "v": x[:, hand_v],
        "tau": logged("tau", 12),
        "normal_force": logged("normal_force", 4),
        "breaking_finger": logged("breaking_finger", 1, -1)[:, 0].astype(int),
        "quality": logged("quality", 3),
        "quality_rate": logged("quality_rate", 1)[:, 0],
    }


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def write_outputs(out: Path, log: dict, metrics: dict, handles: Handles,
                  meshcat: Meshcat | None) -> None:
    _atomic_write(out / "metrics.json",
                  lambda p: p.write_text(json.dumps(metrics, indent=2) + "\n"))
    _atomic_write(out / "log.npz", lambda p: np.savez_compressed(open(p, "wb"), **log))
    hand = HandModel()
    plot_run(log, out, hand.q_min, hand.q_max)
    if meshcat is not None and handles.visualizer is not None:
        handles.visualizer.StopRecording()
        handles.visualizer.PublishRecording()
        _atomic_write(out / "recording.html", lambda p: p.write_text(meshcat.StaticHtml()))
