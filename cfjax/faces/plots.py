"""Plots of results: a run's running cost over time, and a sweep's success per row.

Both take the result dict of ``cfjax.run`` or ``cfjax.run_sweep`` (the JSON ``cfjax run`` and
``cfjax sweep`` write) and save a figure (.png, .pdf, .svg, .jpg) with matplotlib's Agg backend.
"""

import numpy as np


def _figure(*shape, **kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, *plt.subplots(*shape, **kw)


def _save(plt, fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")


def cost(result: dict, path, period: float):
    """Each trial's running cost with a zero command (``result["cost"]``, (steps, trials)) against
    time (s; ``period`` the control period), log scale."""
    plt, fig, ax = _figure(figsize=(7, 3.5))
    c = np.asarray(result["cost"], float)
    row = result["rows"][0]
    few = c.shape[1] <= 8
    for i in range(c.shape[1]):
        ax.plot(period * np.arange(len(c)), c[:, i], lw=1, label=f"seed {row['outcomes'][i]['seed']}" if few else None)
    ax.set(xlabel="time (s)", ylabel="running cost, zero command", title=f"{row['move']} {row['object']} {row['target']}",
           yscale="log")
    if few:
        ax.legend(fontsize=7)
    _save(plt, fig, path)


def sweep(result: dict, path):
    """Success per row (and by the strict criterion where the task has one); beside it, where the
    outcomes have final errors (reorientation), each trial's final position and orientation errors."""
    rows = result["rows"]
    errors = all("final_pos_err" in o for r in rows for o in r["outcomes"])
    plt, fig, ax = _figure(1, 2 if errors else 1, figsize=(10 if errors else 6, 3.8))
    bars = ax[0] if errors else ax
    labels = [f"{r['object']} {r['target']}" for r in rows]
    x = np.arange(len(rows))
    strict = all("success_rate_strict" in r for r in rows)
    width = 0.4 if strict else 0.8
    bars.bar(x - (0.2 if strict else 0.0), [100 * r["success_rate"] for r in rows], width, label="success")
    if strict:
        bars.bar(x + 0.2, [100 * r["success_rate_strict"] for r in rows], width, label="strict")
    bars.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    bars.set(ylabel="success %", ylim=(0, 105))
    bars.legend(fontsize=7)
    if errors:
        for r in rows:
            ax[1].scatter([o["final_pos_err"] for o in r["outcomes"]], [o["final_quat_err"] for o in r["outcomes"]], s=8,
                          label=f"{r['object']} {r['target']}")
        ax[1].set(xlabel="final ‖p − p_ref‖ (m)", ylabel="final 1 − (q·q_ref)²", xscale="log", yscale="log")
        ax[1].legend(fontsize=6, ncol=2)
    _save(plt, fig, path)
