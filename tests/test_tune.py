"""``depthpilot-ground tune``: SPEC validation, the objective against closed forms, and small real studies
(Optuna, SQLite, a Dask LocalCluster): determinism on 1 and 2 workers and across Ctrl-C + --resume,
the winner's parameter files, the held-out campaign, refused trials, a study where every run fails."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("optuna")

from autopilot.param_store import ParamStore
from autopilot.telemetry import TelemetryRates
from campaign.engine import EngineOptions
from campaign.runner import _arm_plan
from depthpilot.config import ConfigError
from harness.presets import load_preset
from tests.conftest import kill_processes, live_descendants
from tune import study as study_mod
from tune.objective import losses, score_rows
from tune.report import write_report
from tune.spec import Constraint, Objective, Statistic, StatisticKind, tune_spec_from_toml
from tune.study import heldout_campaign, run_tune

SPEC = """
[campaign]
runs = 3
seed = 3
duration_s = 8
convergence_window_s = 1

[factors]
initial_depth_m = [-0.5, 0.5]
noise_m = 0.01

[tune]
trials = 5
seed = 1
startup_trials = 2
heldout_runs = 3

[tune.arm]
name = "smc-pd"
preset = "paper"
controller = "smc"
params = { SMC_PHI = 1.0 }

[tune.params]
SMC_K = { lo = 5, hi = 500, scale = "log" }
SMC_LAMBDA = { lo = 0.2, hi = 3 }

[[tune.constraint]]
metric = "peak_thrust_n"
max = 99
"""


def _spec(text: str = SPEC, tmp: Path | None = None) -> Any:
    return tune_spec_from_toml(text, tmp or Path("."), "spec")


def _trials(out: Path) -> list[tuple[int, dict[str, float], float]]:
    import optuna

    s = optuna.load_study(study_name=study_mod.STUDY_NAME, storage=study_mod.storage_url(out))
    return [(t.number, dict(t.params), float(t.value if t.value is not None else math.nan)) for t in s.trials]


# -- the SPEC ----------------------------------------------------------------------------------------

@pytest.mark.parametrize(("old", "new", "message"), [
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_X = { lo = 5, hi = 500 }', "no such MAVLink"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'CTRL_TYPE = { lo = 0, hi = 3 }', "cannot be searched"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_K = { lo = 5, hi = 20000 }', "leaves the param"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_K = { lo = 50, hi = 5 }', "needs lo < hi"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_K = { lo = 0, hi = 5, scale = "log" }', "log scale"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_K = { lo = 15, hi = 500 }', "the start 13"),
    ('SMC_K = { lo = 5, hi = 500, scale = "log" }', 'SMC_K = { lo = 5, hi = 500, step = 1 }', "unknown key"),
    ('SMC_LAMBDA = { lo = 0.2, hi = 3 }', 'SMC_PHI = { lo = 0.2, hi = 3 }', "also fixed"),
    ("heldout_runs = 3", "heldout_seed = 3", "equals [campaign] seed"),
    ('max = 99', 'max = 99\nlevel = 1.5', "level"),
    ('metric = "peak_thrust_n"', 'metric = "thrust"', "tune.constraint[0].metric"),
    ('controller = "smc"', 'controller = "lqr"', "tune.arm.controller"),
    ("[tune]", "[arm]\nname = 'x'\n[tune]", "[tune.arm]"),
])
def test_a_bad_spec_is_refused_with_the_key_named(old: str, new: str, message: str) -> None:
    assert old in SPEC
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        _spec(SPEC.replace(old, new, 1))


def test_a_range_end_that_param_set_would_refuse_is_refused() -> None:
    # eq. (15) needs lambda < alpha: ASMC_LAMBDA's upper end above the start's alpha (0.8) is refused,
    # as a PARAM_SET of it would be.
    text = SPEC.replace('controller = "smc"', 'controller = "asmc"').replace(
        'SMC_K = { lo = 5, hi = 500, scale = "log" }\nSMC_LAMBDA = { lo = 0.2, hi = 3 }',
        'ASMC_LAMBDA = { lo = 0.2, hi = 1.5 }').replace("params = { SMC_PHI = 1.0 }", "")
    with pytest.raises(ConfigError, match=r"ASMC_LAMBDA: 1\.5 is refused"):
        _spec(text)


def test_heldout_samples_share_no_seed_with_the_training_samples() -> None:
    spec = _spec()
    held = spec.heldout_spec(spec.start(), spec.start())
    assert held.settings.seed != spec.campaign.settings.seed
    held_seeds = {x for i in range(held.settings.runs) for x in (held.run_seed(i), held.sensor_seed(i))}
    assert held_seeds and not held_seeds & spec.training_seeds()
    assert [a.name for a in held.arms] == ["smc-pd-start", "smc-pd"]


# -- the objective -----------------------------------------------------------------------------------

def test_statistics_against_closed_forms() -> None:
    x = np.arange(1.0, 11.0)
    assert Statistic(StatisticKind.CVAR, 0.9).of(x) == 10.0          # the worst 10 %: one run
    assert Statistic(StatisticKind.CVAR, 0.75).of(x) == 9.0          # ceil(2.5) = 3 runs: 8, 9, 10
    assert Statistic(StatisticKind.CVAR, 0.9).of(np.arange(24.0)) == 22.0   # 24 runs: the worst 3 (12.5 %)
    assert Statistic(StatisticKind.QUANTILE, 0.9).of(x) == pytest.approx(9.1)
    assert Statistic(StatisticKind.MEAN).of(x) == 5.5
    assert Statistic(StatisticKind.MEDIAN).of(x) == 5.5


def test_failed_runs_count_the_penalty_and_constraints_add_theirs() -> None:
    rows = [{"status": "ok", "rmse_m": 0.01, "peak_thrust_n": 10.0},
            {"status": "not_converged", "rmse_m": 0.03, "peak_thrust_n": 30.0},
            {"status": "diverged", "rmse_m": 9.0, "peak_thrust_n": 100.0},
            {"status": "ok", "rmse_m": math.nan, "peak_thrust_n": 20.0}]
    obj = Objective("rmse_m", Statistic(StatisticKind.MEAN), failure_penalty=5.0, constraint_penalty=2.0)
    assert losses(rows, obj).tolist() == [0.01, 0.03, 5.0, 5.0]
    cap = Constraint("peak_thrust_n", Statistic(StatisticKind.MEAN), 15.0)  # mean over the 3 that flew: 20
    s = score_rows(rows, obj, [cap])
    assert s.score == pytest.approx(10.04 / 4)
    assert s.constraint_values == (pytest.approx(5.0),) and not s.feasible
    assert s.value == pytest.approx(10.04 / 4 + 2.0 * 5.0 / 15.0)
    assert s.failed == 1 and s.runs == 4


# -- real studies ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def base_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    tmp = tmp_path_factory.mktemp("tune")
    spec = _spec(SPEC, tmp)
    out = tmp / "one-worker"
    run_tune(spec, out, EngineOptions(workers=1))
    write_report(spec, out, workers=1, plots=True)
    return spec, out


@pytest.mark.timeout(240)
def test_a_study_is_deterministic_on_two_workers_and_across_ctrl_c_and_resume(
        base_study: tuple[Any, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec, out = base_study
    reference = _trials(out)
    assert len(reference) == 5 and reference[0][1] == {"SMC_K": 13.0, "SMC_LAMBDA": 0.6}  # trial 0: the start
    # Two workers, one of them killed (SIGKILL) in trial 2 once its first batch is back: Dask re-runs
    # the lost batches on the other (or the restarted one); the study is the same.
    two = tmp_path / "two-workers"
    real_fly = study_mod.fly_tasks
    killed: list[int] = []

    def fly_and_kill(client: Any, plan: Any, tasks: Any, size: int, on_rows: Any) -> None:
        def rows_then_kill(rows: Any) -> None:
            on_rows(rows)
            if not killed and len(_trials(two)) == 3:
                # A worker process, by the pid the scheduler knows (its nanny starts a new one).
                pid = int(next(iter(client.run(os.getpid).values())))
                assert pid in live_descendants()
                killed.append(pid)
                kill_processes([pid])
        real_fly(client, plan, tasks, 1, rows_then_kill)

    monkeypatch.setattr(study_mod, "fly_tasks", fly_and_kill)
    run_tune(spec, two, EngineOptions(workers=2), heldout=False)
    monkeypatch.setattr(study_mod, "fly_tasks", real_fly)
    assert killed, "no worker was killed"
    assert _trials(two) == reference
    # Ctrl-C in the middle of trial 3 (its runs in flight): trials 0-2 stored, trial 3 left RUNNING...
    cut = tmp_path / "cut"
    calls = {"n": 0}
    real = study_mod.evaluate

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(study_mod, "evaluate", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_tune(spec, cut, EngineOptions(workers=1), heldout=False)
    monkeypatch.setattr(study_mod, "evaluate", real)
    import optuna

    states = [t.state for t in optuna.load_study(study_name=study_mod.STUDY_NAME,
                                                 storage=study_mod.storage_url(cut)).trials]
    assert states[:3] == [optuna.trial.TrialState.COMPLETE] * 3 and states[3] == optuna.trial.TrialState.RUNNING
    with pytest.raises(ConfigError, match="--resume"):
        run_tune(spec, cut, EngineOptions(workers=1), heldout=False)
    # ... and --resume flies it again with its parameters, then asks what an uninterrupted study asked.
    run_tune(spec, cut, EngineOptions(workers=1), resume=True, heldout=False)
    assert _trials(cut) == reference
    # Ctrl-C inside Optuna's ask of trial 3, one parameter stored and not the other: --resume suggests
    # the missing one as the uninterrupted study did.
    cut2 = tmp_path / "cut-in-ask"
    real_suggest = study_mod.suggest_all
    asked = {"n": 0}

    def cut_in_ask(trial: Any, dists: Any) -> Any:
        asked["n"] += 1
        if asked["n"] == 4:
            name, d = next(iter(dists.items()))
            trial.suggest_float(name, d.low, d.high, log=d.log)
            raise KeyboardInterrupt
        return real_suggest(trial, dists)

    monkeypatch.setattr(study_mod, "suggest_all", cut_in_ask)
    with pytest.raises(KeyboardInterrupt):
        run_tune(spec, cut2, EngineOptions(workers=1), heldout=False)
    monkeypatch.setattr(study_mod, "suggest_all", real_suggest)
    partial = optuna.load_study(study_name=study_mod.STUDY_NAME, storage=study_mod.storage_url(cut2)).trials[3]
    assert partial.state == optuna.trial.TrialState.RUNNING and len(partial.params) == 1
    run_tune(spec, cut2, EngineOptions(workers=1), resume=True, heldout=False)
    assert _trials(cut2) == reference


def test_the_winner_files_fly_the_winner_and_the_report_holds_the_heldout_comparison(
        base_study: tuple[Any, Path]) -> None:
    spec, out = base_study
    report = (out / "report.md").read_text()
    for section in ("## Throughput", "## Winner", "## Held out", "## Parameter importances", "## Best trials",
                    "history.png", "runs/s per core"):
        assert section in report
    for png in ("history.png", "slices.png", "importances.png", "heldout/cdfs.png",
                "heldout/convergence_km.png"):
        assert (out / png).stat().st_size > 5000
    held_report = (out / "heldout" / "report.md").read_text()
    assert "## Convergence" in held_report and "in operation" in held_report
    best = min((t for t in _trials(out)), key=lambda t: (t[2], t[0]))
    doc = json.loads((out / "params.json").read_text())
    # params.json is the --params-file format: loaded over the preset it gives the config flown.
    base = load_preset("paper", None, None).autopilot
    loaded = ParamStore(base, TelemetryRates(), out / "params.json").config
    assert loaded == _arm_plan(spec.trial_spec(best[1]), 0).autopilot
    assert {"CTRL_TYPE", "SMC_PHI", "SMC_K", "SMC_LAMBDA"} <= set(doc["params"])
    parm = [ln.split() for ln in (out / "params.parm").read_text().splitlines() if not ln.startswith("#")]
    assert {n: float(v) for n, v in parm} == pytest.approx(doc["params"], rel=1e-7)
    # The held-out campaign: start and winner, paired, on other seeds; its SPEC flies again as a campaign.
    import pyarrow.parquet as pq

    held = pq.read_table(out / "heldout" / "runs.parquet").to_pylist()
    assert sorted({r["arm"] for r in held}) == ["smc-pd", "smc-pd-start"] and len(held) == 6
    assert not {r["seed"] for r in held} & spec.training_seeds()
    again = heldout_campaign(spec, best[1])
    assert (out / "heldout" / "spec.toml").read_text() == again.text


@pytest.mark.timeout(180)
def test_refused_trials_and_a_cmaes_study(tmp_path: Path) -> None:
    import optuna

    text = SPEC.replace("trials = 5", 'trials = 3\nsampler = "cmaes"')
    spec = _spec(text, tmp_path)
    out = tmp_path / "cma"
    run_tune(spec, out, EngineOptions(workers=1), trials=2, heldout=False)
    # A combination the ranges allow but the autopilot refuses (make_plan's ConfigError, e.g. lambda >=
    # alpha for the ASMC) is recorded as refused, scored as if every run failed, and never wins.
    study = optuna.load_study(study_name=study_mod.STUDY_NAME, storage=study_mod.storage_url(out))
    study.enqueue_trial({"SMC_K": 6.0, "SMC_LAMBDA": 0.25})
    real = study_mod.evaluate

    def refuse(client: Any, s: Any, values: Any, workers: int) -> Any:
        if values["SMC_K"] == 6.0:
            return [], None, "arm tuned: factors at their bounds or params give an invalid run: test"
        return real(client, s, values, workers)

    mp = pytest.MonkeyPatch()
    mp.setattr(study_mod, "evaluate", refuse)
    try:
        run_tune(spec, out, EngineOptions(workers=1), trials=3, resume=True, heldout=False)
    finally:
        mp.undo()
    trials = optuna.load_study(study_name=study_mod.STUDY_NAME, storage=study_mod.storage_url(out)).trials
    assert len(trials) == 3
    assert trials[2].user_attrs["refused"] and trials[2].value == pytest.approx(5.0 + 5.0)
    best = study_mod.best_trial(study)
    assert best is not None and best.number != 2


def test_a_study_where_every_run_fails_recommends_nothing(tmp_path: Path) -> None:
    # divergence_m 1 um: every run "diverges" after its transient.
    text = SPEC.replace("convergence_window_s = 1", "convergence_window_s = 1\ndivergence_m = 0.000001")
    text = text.replace("trials = 5", "trials = 2")
    (tmp_path / "spec.toml").write_text(text)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "ground.cli", "tune", str(tmp_path / "spec.toml"), "--out",
                           str(out), "--workers", "1", "--no-progress", "--no-plots"], capture_output=True,
                          text=True, timeout=150)
    assert proc.returncode == 1, proc.stderr
    assert "nothing recommended" in proc.stderr
    assert "## No winner" in (out / "report.md").read_text()
    assert not (out / "params.json").exists()
    bad = subprocess.run([sys.executable, "-m", "ground.cli", "tune", str(tmp_path / "spec.toml"), "--out",
                          str(out)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "already holds a study" in bad.stderr


def test_the_spec_validation_reads_the_arm_like_a_campaign() -> None:
    spec = _spec()
    assert spec.arm.params == (("SMC_PHI", 1.0),)
    cs = spec.trial_spec({"SMC_K": 40.0, "SMC_LAMBDA": 1.0})
    assert dict(cs.arms[0].params) == {"SMC_PHI": 1.0, "SMC_K": 40.0, "SMC_LAMBDA": 1.0}
    assert dataclasses.replace(spec.campaign, arms=()).settings.runs == 3


def test_the_shipped_studies_load_and_their_ranking_campaigns_fly_unseen_samples() -> None:
    from campaign.spec import load_spec

    root = Path(__file__).resolve().parent.parent / "campaigns"
    for family in ("tune-bluerov2", "tune-paper"):
        files = [p for p in sorted((root / family).glob("*.toml")) if p.name != "ranking.toml"]
        specs = [tune_spec_from_toml(p.read_text(), p.parent, str(p)) for p in files]
        assert len(specs) >= 6
        seen: set[int] = set()
        for s in specs:
            held = s.heldout_spec(s.start(), s.start())
            seen |= s.training_seeds() | {x for i in range(held.settings.runs)
                                          for x in (held.run_seed(i), held.sensor_seed(i))}
        ranking = root / family / "ranking.toml"
        if ranking.is_file():
            r = load_spec(ranking)
            mine = {x for i in range(r.settings.runs) for x in (r.run_seed(i), r.sensor_seed(i))}
            assert not mine & seen
