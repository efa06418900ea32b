"""Headless matplotlib figures (Agg backend, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from depthpilot.wire import CM_PER_M, CM_S_PER_M_S, usec_to_s
from ground.logread import named_internals


def _joined(streams: dict, name: str) -> dict:
    """ctrl columns with sim_truth joined on time_usec (NaN where the log has no truth)."""
    import numpy as np

    ctrl = streams.get("ctrl")
    if ctrl is None or len(ctrl.get("time_usec", ())) == 0:
        raise ValueError(f"{name}: no 'ctrl' telemetry to plot")
    t_usec = np.asarray(ctrl["time_usec"], dtype=np.int64)
    out = {"time_s": usec_to_s(t_usec), **{k: np.asarray(v, dtype=float) for k, v in ctrl.items()
                                      if np.asarray(v).dtype.kind in "fiub"}}
    truth = streams.get("sim_truth")
    for col in ("depth_m", "heave_rate_m_s"):
        values = np.full(t_usec.size, np.nan)
        if truth is not None and len(truth.get("time_usec", ())):
            tt = np.asarray(truth["time_usec"], dtype=np.int64)
            order = np.argsort(tt)
            idx = np.searchsorted(tt[order], t_usec)
            ok = idx < tt.size
            hit = np.zeros(t_usec.size, dtype=bool)
            hit[ok] = tt[order][idx[ok]] == t_usec[ok]
            values[hit] = np.asarray(truth[col], dtype=float)[order][idx[hit]]
        out["truth_" + col] = values
    return out


def plot_log(streams: dict, out_dir: Path, name: str) -> list[Path]:
    """PNG figures of one log: depth, error, thrust, gains, estimator error (units on the axes)."""
    import numpy as np

    d = _joined(streams, name)
    t = d["time_s"]
    has_truth = bool(np.any(np.isfinite(d["truth_depth_m"])))
    depth = d["truth_depth_m"] if has_truth else d["depth_est_m"]
    source = "SITL ground truth" if has_truth else "estimate (no ground truth in the log)"
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig: object, suffix: str) -> None:
        path = out_dir / f"{name}_{suffix}.png"
        fig.tight_layout()  # type: ignore[attr-defined]
        fig.savefig(path, dpi=110)  # type: ignore[attr-defined]
        plt.close(fig)  # type: ignore[arg-type]
        paths.append(path)

    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, d["depth_ref_m"], "--", label="setpoint z_d")
    if has_truth:
        ax.plot(t, d["truth_depth_m"], label="depth (SITL truth)")
    ax.plot(t, d["depth_est_m"], lw=0.8, label="depth (estimate)")
    ax.invert_yaxis()
    ax.set(xlabel="simulated time (s)", ylabel="depth, + down (m)", title=f"{name}: depth")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    save(fig, "depth")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, (depth - d["depth_ref_m"]) * CM_PER_M, color="tab:green")
    ax.set(xlabel="simulated time (s)", ylabel="error z - z_d (cm)",
           title=f"{name}: tracking error vs {source}")
    ax.grid(True, alpha=0.3)
    save(fig, "error")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, d["thrust_n"], color="tab:red", lw=0.8)
    ax.set(xlabel="simulated time (s)", ylabel="thrust, + down (N)", title=f"{name}: thrust command")
    ax.grid(True, alpha=0.3)
    save(fig, "thrust")
    for kind, internals in named_internals(streams["ctrl"]).items():
        fig, axes = plt.subplots(len(internals), 1, figsize=(9, 1.6 * len(internals) + 1), sharex=True,
                                 squeeze=False)
        order = np.argsort(np.asarray(streams["ctrl"]["time_usec"], dtype=np.int64), kind="stable")
        t_raw = usec_to_s(np.asarray(streams["ctrl"]["time_usec"], dtype=np.int64)[order])
        for ax, (label, col) in zip(axes[:, 0], internals.items(), strict=True):
            ax.plot(t_raw, col[order], lw=0.8)
            ax.set_ylabel(label, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_title(f"{name}: {kind} controller internals (units: docs/protocol.md)")
        axes[-1, 0].set_xlabel("simulated time (s)")
        save(fig, f"{kind}_internals")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    a1.plot(t, (d["depth_est_m"] - d["truth_depth_m"]) * CM_PER_M)
    a1.set(ylabel="depth error (cm)", title=f"{name}: estimator minus SITL truth")
    a2.plot(t, (d["rate_est_m_s"] - d["truth_heave_rate_m_s"]) * CM_S_PER_M_S)
    a2.set(xlabel="simulated time (s)", ylabel="heave-rate error (cm/s)")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    save(fig, "estimator")
    return paths
