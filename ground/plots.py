"""Headless matplotlib figures (Agg backend, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ground.inprocess import RunRecord


def plot_scenario(record: RunRecord, title: str, path: Path) -> None:
    """The paper's figure layout: (a) depth, desired depth and error; (b) thrust."""
    fig, (ax_z, ax_u) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    t = record.time_s
    ax_z.plot(t, record.depth_true_m, label="depth z (truth)", lw=1.2)
    ax_z.plot(t, record.depth_ref_m, "--", label="desired depth $z_d$", lw=1.2)
    ax_z.plot(t, record.error_m, label=r"error $z - z_d$", lw=1.0)
    ax_z.set_ylabel("depth, + down (m)")
    ax_z.set_title("(a) vertical displacement and tracking error")
    ax_z.grid(True, alpha=0.3)
    ax_z.legend(loc="best", fontsize=8)
    ax_u.plot(t, record.thrust_n, lw=0.8, color="tab:red")
    ax_u.set_xlabel("time (s)")
    ax_u.set_ylabel("thrust u, + down (N)")
    ax_u.set_title("(b) control input (thrust force)")
    ax_u.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _joined(streams: dict, name: str) -> dict:
    """ctrl columns with sim_truth joined on time_usec (NaN where the log has no truth)."""
    import numpy as np

    ctrl = streams.get("ctrl")
    if ctrl is None or len(ctrl.get("time_usec", ())) == 0:
        raise ValueError(f"{name}: no 'ctrl' telemetry to plot")
    t_usec = np.asarray(ctrl["time_usec"], dtype=np.int64)
    out = {"time_s": t_usec / 1e6, **{k: np.asarray(v, dtype=float) for k, v in ctrl.items()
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
    ax.plot(t, (depth - d["depth_ref_m"]) * 100.0, color="tab:green")
    ax.set(xlabel="simulated time (s)", ylabel="error z - z_d (cm)",
           title=f"{name}: tracking error vs {source}")
    ax.grid(True, alpha=0.3)
    save(fig, "error")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, d["thrust_n"], color="tab:red", lw=0.8)
    ax.set(xlabel="simulated time (s)", ylabel="thrust, + down (N)", title=f"{name}: thrust command")
    ax.grid(True, alpha=0.3)
    save(fig, "thrust")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    gains = (("k1", "k1 (N s/m)"), ("k2", "k2 (N s^2/m)"), ("theta1", "theta1"), ("theta2", "theta2"))
    for col, label in gains:
        ax.plot(t, d[col], label=label)
    ax.set(xlabel="simulated time (s)", ylabel="gain (controller units)", title=f"{name}: controller gains")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    save(fig, "gains")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    a1.plot(t, (d["depth_est_m"] - d["truth_depth_m"]) * 100.0)
    a1.set(ylabel="depth error (cm)", title=f"{name}: estimator minus SITL truth")
    a2.plot(t, (d["rate_est_m_s"] - d["truth_heave_rate_m_s"]) * 100.0)
    a2.set(xlabel="simulated time (s)", ylabel="heave-rate error (cm/s)")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    save(fig, "estimator")
    return paths
