"""Evaluation of trained runs: deterministic rollouts per walking mode, the thesis's analyses
(Table 8.1, Figs 8.2-8.4), videos, an HTML report, wandb logging, and run comparison.

Entry points: ``python -m footsteps.evaluate run=PATH`` and ``python -m footsteps.compare
runs=[A,B]``; the Python API is :func:`footsteps.evaluation.pipeline.evaluate_run` and
:func:`footsteps.evaluation.comparison.compare_runs`. Heavy modules (torch, mujoco) are only
imported by the modules that need them, so importing this package is cheap.
"""
