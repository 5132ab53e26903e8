"""The impact criteria of MODEL.md §6 computed afterwards from a recorded time history,
in plain numpy, to check the values the kernel accumulates as it runs. Imports nothing
from pistonnes.

history: dict of per-step arrays (e_t, e_b, gamma [m, m, rad], e_t_d, e_b_d [m/s],
e_t_dd, e_b_dd [m/s^2], W_t, W_b [N]: the load on whichever wall each end touches),
one sample per step from step 0. cycle_start[k]: first step of cycle k; the last entry
ends the run.

Like the kernel (pistonnes/kernels/metrics.py), a cycle's maxima (severities, peak
force, peak angles, the pendulum's largest excursion behind the bore margin) are rounded
once to float32; rounding is monotone, so that is the float32 of the exact maximum.
The metrics it computes are the metrics table's (pistonnes/model/metrics.py), which
tests/test_metric_registry.py checks.
"""

from __future__ import annotations

import numpy as np


def per_cycle_metrics(h: dict, cycle_start, clearance, m_eq, dt, geometry=None) -> dict[str, np.ndarray]:
    """Each metric for each cycle [n_cycles]. geometry = dict(L, a, L_t, C_p, bore) adds
    the pendulum metrics and the bore margin (the smallest over the pendulums): L_t a
    length for one pendulum (history key gamma), or a list of lengths for several
    (gamma_1, gamma_2, ...; metrics gamma_peak_1, rel_angle_peak_1, ...)."""
    n_cycles = len(cycle_start) - 1
    steps = np.arange(cycle_start[-1])  # states that belong to a cycle
    cycle = np.searchsorted(cycle_start, steps, side="right") - 1

    def side(e):
        return np.where(e > clearance, 1, np.where(e < -clearance, -1, 0))

    out = {
        k: np.zeros(n_cycles)
        for k in (
            "severity_top",
            "severity_bottom",
            "impacts_top",
            "impacts_bottom",
            "contacts_top",
            "contacts_bottom",
            "energy",
            "slap_ke",
            "force_peak",
        )
    }
    power = np.zeros(len(steps))
    for end, e_key, v_key, a_key, w_key in (
        ("top", "e_t", "e_t_d", "e_t_dd", "W_t"),
        ("bottom", "e_b", "e_b_d", "e_b_dd", "W_b"),
    ):
        e, v, a, w = (np.asarray(h[k])[steps] for k in (e_key, v_key, a_key, w_key))
        s = side(e)
        rate = s * v
        power += w * rate
        np.maximum.at(out["severity_" + end], cycle, np.abs(a))
        np.maximum.at(out["force_peak"], cycle, w)
        previous = np.concatenate([[0], s[:-1]])
        onset = (s != 0) & (s != previous)
        np.add.at(out["contacts_" + end], cycle[onset], 1.0)
        np.add.at(out["slap_ke"], cycle[onset], 0.5 * m_eq * rate[onset] ** 2)
        # side-to-side: an onset on the wall opposite to the one last touched
        walls = s[onset]
        swapped = np.concatenate([[False], walls[1:] != walls[:-1]])
        np.add.at(out["impacts_" + end], cycle[onset][swapped], 1.0)
    # trapezoids between consecutive steps, the first from rest (zero power before step 0)
    increments = 0.5 * dt * (np.concatenate([[0.0], power[:-1]]) + power)
    np.add.at(out["energy"], cycle, increments)
    if geometry is not None:
        g = geometry
        e_t, e_b = np.asarray(h["e_t"])[steps], np.asarray(h["e_b"])[steps]
        beta = (e_t - e_b) / g["L"]
        e_pin = (1 - g["a"] / g["L"]) * e_t + g["a"] / g["L"] * e_b
        # one pendulum: h["gamma"], a float L_t; several: h["gamma_1"], ..., a list of L_t
        several = not np.isscalar(g["L_t"])
        lengths = list(g["L_t"]) if several else [g["L_t"]]
        excursion = np.zeros(n_cycles)
        for j, L_t in enumerate(lengths, start=1):
            suffix = f"_{j}" if several else ""
            gamma = np.asarray(h["gamma" + suffix])[steps]
            for name, value in (("gamma_peak", np.abs(gamma)), ("rel_angle_peak", np.abs(gamma - beta))):
                out[name + suffix] = np.zeros(n_cycles)
                np.maximum.at(out[name + suffix], cycle, value)
                out[name + suffix] = to_float32(out[name + suffix])
            # the pendulum masses' largest distance from the axis, any pendulum
            np.maximum.at(excursion, cycle, np.abs(e_pin + g["C_p"] - L_t * np.sin(gamma)))
        out["bore_margin"] = 0.5 * g["bore"] - to_float32(excursion)
    for k in MAXIMA:
        if k in out:
            out[k] = to_float32(out[k])
    return out


MAXIMA = ("severity_top", "severity_bottom", "force_peak", "gamma_peak", "rel_angle_peak")


def to_float32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x).astype(np.float32).astype(np.float64)


def cycle_statistics(per_cycle: dict, n_warmup: int) -> dict[str, tuple[float, float]]:
    """(mean, sample std) over the evaluation cycles; the bore margin's minimum."""
    out = {}
    for k, values in per_cycle.items():
        ev = values[n_warmup:]
        if k == "bore_margin":
            out[k] = (ev.min(), np.nan)
        else:
            out[k] = (ev.mean(), ev.std(ddof=1) if len(ev) > 1 else np.nan)
    return out
