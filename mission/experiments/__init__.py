"""The paper's experiments (section V): the parametric analysis over scale and the comparative study.

``perimeter-mav experiment scale|compare`` (see :mod:`mission.experiments.cli`); docs/experiments.md.
"""

from mission.experiments.cli import build_experiment_parser, experiment_main

__all__ = ["build_experiment_parser", "experiment_main"]
