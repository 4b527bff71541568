"""Success: the paper's criterion and a strict one, tracked step by step as one pure function.

:func:`track` is shared by every loop (the CPU loop of :mod:`cfjax.loop` and the batched MJX sweep
of :mod:`cfjax.sweep`); :func:`outcome` reads a trial's result from its tracker, and
:func:`summarize` makes one row of the paper's table from outcomes.
"""

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import model
from cfjax._pytree import pytree_dataclass
from cfjax.rotations import quat_angle
from cfjax.tasks import Task

#: The paper's criterion: c_pos ≤ 0.1 and c_quat ≤ 0.05 for 15 consecutive steps.
PAPER = (0.1, 0.05)
#: A stricter one: ≤ 2 cm and ≤ 10°, also for 15 steps.
STRICT_POS, STRICT_DEG = 0.02, 10.0
HOLD_STEPS = 15
#: An object this far below the tray's surface (m) has fallen off.
FELL = 0.1
RUNNING, FELL_OFF, NON_FINITE = 0, 1, 2


@pytree_dataclass
class Tracker:
    """Success bookkeeping of one trial (a pytree; batch it with vmap).

    Attributes:
      run, run_strict: consecutive steps meeting each criterion. hit, hit_strict: the step at which
      the 15-step window completed (−1: not yet). window: (15, 2) the last (c_pos, c_quat) values.
      precision: (4,) mean and std of ‖p − p_ref‖ and of 1 − (q·q_ref)² over the first window.
      status: RUNNING, FELL_OFF or NON_FINITE; status_step: when it changed.
      final: (2,) the last (c_pos, c_quat) observed while running.
    """

    run: jax.Array
    run_strict: jax.Array
    hit: jax.Array
    hit_strict: jax.Array
    window: jax.Array
    precision: jax.Array
    status: jax.Array
    status_step: jax.Array
    final: jax.Array

    @staticmethod
    def new() -> "Tracker":
        i = lambda v: jnp.asarray(v, jnp.int32)
        return Tracker(i(0), i(0), i(-1), i(-1), jnp.zeros((HOLD_STEPS, 2)), jnp.zeros(4), i(RUNNING), i(-1), jnp.zeros(2))

    @property
    def done(self):
        return (self.status != RUNNING) | ((self.hit >= 0) & (self.hit_strict >= 0))


def track(tr: Tracker, t, task: Task, x: model.State, tray_top) -> Tracker:
    """Update ``tr`` with the state ``x`` observed at control step ``t`` (before acting)."""
    t = jnp.asarray(t, jnp.int32)
    c_pos, c_quat = task.to_goal(x)
    angle = jnp.rad2deg(quat_angle(x.q_o[3:], task.quat_ref))
    finite = jnp.all(jnp.isfinite(x.q_o)) & jnp.all(jnp.isfinite(x.v_o)) & jnp.all(jnp.isfinite(x.q_r))
    fell = x.q_o[2] < tray_top - FELL
    active = tr.status == RUNNING
    ok = (c_pos <= PAPER[0]) & (c_quat <= PAPER[1])
    ok_strict = (c_pos <= STRICT_POS) & (angle <= STRICT_DEG)
    run = jnp.where(ok, tr.run + 1, 0)
    run_strict = jnp.where(ok_strict, tr.run_strict + 1, 0)
    window = jnp.where(tr.hit < 0, jnp.roll(tr.window, -1, axis=0).at[-1].set(jnp.stack([c_pos, c_quat])), tr.window)
    first = (tr.hit < 0) & (run >= HOLD_STEPS)
    hit = jnp.where(first, t, tr.hit)
    precision = jnp.where(first, jnp.concatenate([window.mean(0), window.std(0)])[jnp.array([0, 2, 1, 3])], tr.precision)
    hit_strict = jnp.where((tr.hit_strict < 0) & (run_strict >= HOLD_STEPS), t, tr.hit_strict)
    status = jnp.where(~finite, NON_FINITE, jnp.where(fell, FELL_OFF, RUNNING))
    new = Tracker(run, run_strict, hit, hit_strict, window, precision, status.astype(jnp.int32),
                  jnp.where(status != RUNNING, t, -1).astype(jnp.int32), jnp.stack([c_pos, c_quat]))
    keep_old = ~active | tr.done
    return jax.tree.map(lambda a, b: jnp.where(keep_old, a, b), tr, new)


def outcome(tr: Tracker) -> dict:
    """A trial's outcome from its (host) tracker: success flags, steps, Table I precision, reason."""
    tr = jax.tree.map(np.asarray, tr)
    hit, hit_s = int(tr.hit), int(tr.hit_strict)
    if int(tr.status) == RUNNING:
        reason = "success" if hit >= 0 and hit_s >= 0 else ("success (paper criterion only)" if hit >= 0 else "timeout")
    else:
        what = "fell off the tray" if int(tr.status) == FELL_OFF else "non-finite state"
        reason = ("success, then " if hit >= 0 else "") + f"{what} at step {int(tr.status_step)}"
    p = [float(v) for v in tr.precision]
    return {
        "success": hit >= 0, "success_strict": hit_s >= 0,
        "steps": hit + 1 if hit >= 0 else None, "steps_strict": hit_s + 1 if hit_s >= 0 else None,
        "pos_err": p[0] if hit >= 0 else None, "pos_err_std": p[1] if hit >= 0 else None,
        "quat_err": p[2] if hit >= 0 else None, "quat_err_std": p[3] if hit >= 0 else None,
        "final_pos_err": float(tr.final[0]), "final_quat_err": float(tr.final[1]),
        "reason": reason,
    }


def summarize(outcomes: list[dict]) -> dict:
    """One row of the paper's table from trial outcomes (dicts with :func:`outcome`'s keys)."""
    ok = [o for o in outcomes if o["success"]]
    mean = lambda key: float(np.mean([o[key] for o in ok])) if ok else None
    return {
        "trials": len(outcomes),
        "success_rate": float(np.mean([o["success"] for o in outcomes])),
        "success_rate_strict": float(np.mean([o["success_strict"] for o in outcomes])),
        "pos_err_mean": mean("pos_err"), "pos_err_std": mean("pos_err_std"),
        "quat_err_mean": mean("quat_err"), "quat_err_std": mean("quat_err_std"),
        "steps_mean": mean("steps"),
    }


def table_row(label: tuple, s: dict) -> tuple:
    pm = lambda m, sd: "-" if m is None else f"{m:.3f} ± {sd:.3f}"
    return (*label, s["trials"], f"{100 * s['success_rate']:.1f} %", f"{100 * s['success_rate_strict']:.1f} %",
            pm(s["pos_err_mean"], s["pos_err_std"]), pm(s["quat_err_mean"], s["quat_err_std"]),
            "-" if s["steps_mean"] is None else f"{s['steps_mean']:.0f}")


TABLE_HEADERS = ("trials", "success", "strict", "‖p−p_ref‖", "1−(q·q_ref)²", "steps")
