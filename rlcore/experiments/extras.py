"""Which of rlcore's optional extras an experiment needs: the main job installs only those.

The built-in suite needs none (core dependencies only). A file naming a deep learner needs
``deep`` (PyTorch), and ``--backend ray`` needs ``ray``. ``python -m rlcore.experiments.extras
[FILE] [--backend B]`` prints the extras, comma-separated (nothing when none are needed), and
on stderr one line per extra saying why; ``scripts/main.sh`` uses it before it runs the
experiment. A file that cannot be read or parsed needs nothing here: ``rlcore experiment``
then reports what is wrong with it.

>>> from rlcore.experiments import builtin_suite
>>> required_extras(builtin_suite(), "process")
{}
"""

from __future__ import annotations

import argparse
import sys

from rlcore.experiments.experiment_file import builtin_suite, load_experiment
from rlcore.experiments.registry import LEARNERS
from rlcore.experiments.spec import Experiment, ExperimentError

__all__ = ["EXTRA_CONTENTS", "required_extras"]

#: extra -> what it installs (for the one-line message).
EXTRA_CONTENTS = {
    "deep": "PyTorch, CPU build (about 750 MB)",
    "ray": "Ray (about 250 MB)",
}


def required_extras(experiment: Experiment, backend: str) -> dict[str, str]:
    """Extra -> the reason it is needed, for ``experiment`` run on ``backend``."""
    needed: dict[str, str] = {}
    for grid in experiment.grids:
        for entry in grid.learners:
            extra = LEARNERS[entry.name].extra
            if extra is not None and extra not in needed:
                needed[extra] = f"grid {grid.name!r} names {entry.name!r}"
    if backend == "ray":
        needed["ray"] = "the backend is ray"
    return needed


def main(arguments: list[str]) -> int:
    """Print the extras the experiment of ``rlcore experiment ARGUMENTS`` needs."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("file", nargs="?")
    parser.add_argument("--backend", default="process")
    for option in ("--out", "--workers", "--address", "--threads"):  # rlcore experiment's values
        parser.add_argument(option)
    known, _ = parser.parse_known_args(arguments)
    try:
        experiment = builtin_suite() if known.file is None else load_experiment(known.file)
    except ExperimentError:
        return 0
    needed = required_extras(experiment, known.backend)
    for extra, reason in needed.items():
        print(
            f"{reason}: installing rlcore[{extra}] ({EXTRA_CONTENTS.get(extra, extra)})",
            file=sys.stderr,
        )
    print(",".join(needed))
    return 0


if __name__ == "__main__":  # pragma: no cover - run by scripts/main.sh
    sys.exit(main(sys.argv[1:]))
