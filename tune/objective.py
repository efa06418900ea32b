"""A trial's score from its campaign rows: the objective, failures, constraints. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tune.spec import Constraint, Objective


@dataclass(frozen=True, slots=True)
class TrialScore:
    """What one trial scored on its runs."""

    value: float
    """Minimized by the sampler: :attr:`score` + the constraint penalty."""
    score: float
    """The objective's statistic over every run, failed runs at the failure penalty."""
    runs: int
    failed: int
    constraint_values: tuple[float, ...]
    """Per constraint, its statistic minus its max (<= 0: satisfied; Optuna's convention)."""

    @property
    def feasible(self) -> bool:
        return all(c <= 0.0 for c in self.constraint_values)


def losses(rows: Sequence[Mapping[str, Any]], objective: Objective) -> np.ndarray:
    """Per run, the objective's metric, or the failure penalty for a failed run (or a metric that is
    not a finite number, e.g. the RMSE after convergence of a run that never converged)."""
    out = np.empty(len(rows))
    for i, r in enumerate(rows):
        v = r.get(objective.metric, math.nan)
        bad = r["status"] in objective.failed_statuses or not (isinstance(v, float | int) and math.isfinite(v))
        out[i] = objective.failure_penalty if bad else float(v)
    return out


def score_rows(rows: Sequence[Mapping[str, Any]], objective: Objective,
               constraints: Sequence[Constraint]) -> TrialScore:
    """The trial's score. A constraint is taken over the runs that did not fail; with none, it
    counts as violated by its whole max (the trial is infeasible)."""
    if not rows:
        raise ValueError("a trial without runs")
    loss = losses(rows, objective)
    score = objective.statistic.of(loss)
    flew = [r for r in rows if r["status"] not in objective.failed_statuses]
    cvals = []
    for c in constraints:
        v = np.array([float(r[c.metric]) for r in flew], dtype=float)
        v = v[np.isfinite(v)]
        cvals.append(c.statistic.of(v) - c.max_value if v.size else c.max_value)
    penalty = objective.constraint_penalty * sum(max(0.0, cv) / c.max_value
                                                 for cv, c in zip(cvals, constraints, strict=True))
    failed = len(rows) - len(flew)
    return TrialScore(score + penalty, score, len(rows), failed, tuple(cvals))
