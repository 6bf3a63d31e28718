"""Results out of the store: CSV files, Stable-Baselines3 monitor files, TensorBoard events.

Only finished runs have metric rows (:mod:`rlcore.experiments.store`), so an export taken
while a runner is at work holds whole runs only.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rlcore.experiments.store import ResultsStore

__all__ = ["export_csv", "export_tensorboard"]


def export_csv(store: ResultsStore, folder: str | Path) -> list[Path]:
    """Write runs.csv, metrics.csv and one SB3-style ``monitor/<run>.monitor.csv`` per run."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    runs = store.runs()
    columns = ["id", "key", "learner", "env", "seed", "status", "started", "ended", "wall_time"]
    with open(folder / "runs.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow([*columns, "config"])
        for run in runs:
            writer.writerow([*(run[c] for c in columns), json.dumps(run["config"])])
    with open(folder / "metrics.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "step", "episode", "name", "value"])
        writer.writerows(
            store.connection.execute(
                "SELECT run, step, episode, name, value FROM metrics ORDER BY rowid"
            )
        )
        for run, name in store.connection.execute(
            "SELECT DISTINCT run, name FROM series ORDER BY run, name"
        ).fetchall():
            for steps, episodes, values in store.series(run, name):
                writer.writerows(
                    (run, step, episode, name, value)
                    for step, episode, value in zip(
                        steps.tolist(), episodes.tolist(), values.tolist(), strict=True
                    )
                )
    written = [folder / "runs.csv", folder / "metrics.csv"]
    for run in runs:
        written.append(_export_monitor(store, folder / "monitor", run))
    return written


def _export_monitor(store: ResultsStore, folder: Path, run: dict[str, Any]) -> Path:
    """Stable-Baselines3's monitor.csv: a JSON comment line, then r, l, t per episode."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"run{run['id']:05d}.monitor.csv"
    returns = store.metric_rows(run["id"], "rollout/episode_return")
    lengths = store.metric_rows(run["id"], "rollout/episode_length")
    times = store.metric_rows(run["id"], "rollout/episode_time")
    header = {"t_start": run["started"] or 0.0, "env_id": run["env"], "key": run["key"]}
    with open(path, "w", newline="", encoding="utf-8") as handle:
        handle.write("#" + json.dumps(header) + "\n")
        writer = csv.writer(handle)
        writer.writerow(["r", "l", "t"])
        for index, (_, _, value) in enumerate(returns):
            length = int(lengths[index][2]) if index < len(lengths) else ""
            elapsed = round(times[index][2], 6) if index < len(times) else ""
            writer.writerow([value, length, elapsed])
    return path


def export_tensorboard(store: ResultsStore, folder: str | Path) -> list[Path]:
    """Write one TensorBoard event folder per run (needs the ``tensorboard`` package).

    Scalars are the metrics table, with the metric name as the tag and the step (or, for
    per-episode metrics without a step, the episode) as the step. Written with
    tensorboard's own event-file writer, so neither torch nor TensorFlow is needed.
    """
    import importlib.util

    if importlib.util.find_spec("tensorboard") is None:
        raise RuntimeError(
            "TensorBoard export needs the tensorboard package: pip install tensorboard"
        )
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    folder = Path(folder)
    written = []
    for run in store.runs():
        target = folder / f"run{run['id']:05d}"
        writer = EventFileWriter(str(target))
        for name in store.metric_names(run["id"]):
            for step, episode, value in store.metric_rows(run["id"], name):
                summary = Summary(value=[Summary.Value(tag=name, simple_value=float(value))])
                position = step if step is not None else episode
                writer.add_event(
                    Event(wall_time=time.time(), step=int(position or 0), summary=summary)
                )
        writer.close()
        written.append(target)
    return written
