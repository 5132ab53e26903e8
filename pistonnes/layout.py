"""Column layouts shared by the kernels and the host code (no Warp, no I/O here).

A batch of designs is a [n_designs, len(PARAMS)] array of per-design parameters, an
operating-point index per design, and the operating points' drive tables. The kernels
return a [n_designs, N_STATS] array of cycle statistics and a flag per design.
"""

# Per-design parameters, SI: the piston's (they define the 2-DOF baseline) and the
# absorber's. Any of them can vary across a batch without recompiling.
PARAMS = (
    "m_pis",  # piston mass [kg]
    "m_pin",  # pin mass [kg]
    "I_pis",  # piston inertia about its CG [kg m^2]
    "a",  # skirt top to pin [m]
    "b",  # skirt top to CG [m]
    "L",  # skirt length [m]
    "C_p",  # pin offset [m]
    "C_g",  # CG offset [m]
    "clearance",  # radial clearance [m]
    "k_H",  # Hertz coefficient [N/m^1.5]
    "zeta_H",  # contact damping ratio [-]
    "mass_ratio",  # m_t / (m_pis + m_pin) [-]
    "L_t",  # pendulum length [m]
    "k_t",  # cubic torsional stiffness [N m/rad^3]
    "k_l",  # linear torsional stiffness [N m/rad]
    "c_t",  # torsional damping [N m s/rad]
    "bore",  # cylinder bore [m], for the pendulum's bore check
)
P = {name: i for i, name in enumerate(PARAMS)}
PISTON_PARAMS = PARAMS[:11]
ABSORBER_PARAMS = PARAMS[11:16]

# Per-cycle metrics (MODEL.md §6), in the order the kernels accumulate them, with units.
METRICS = (
    ("severity_top", "m/s^2"),  # max |e_t_dd| over the cycle
    ("severity_bottom", "m/s^2"),  # max |e_b_dd|
    ("impacts_top", "1/cycle"),  # side-to-side translations of the skirt top
    ("impacts_bottom", "1/cycle"),
    ("contacts_top", "1/cycle"),  # contact onsets at the skirt top, either wall
    ("contacts_bottom", "1/cycle"),
    ("energy", "J/cycle"),  # sum over corners of the integral of W d(delta)
    ("slap_ke", "J/cycle"),  # sum of 1/2 m_eq delta_dot^2 at contact onsets
    ("force_peak", "N"),  # largest corner load
    ("gamma_peak", "rad"),  # max |gamma|
    ("rel_angle_peak", "rad"),  # max |gamma - beta|
)
METRIC_NAMES = tuple(m for m, _ in METRICS)
N_METRICS = len(METRICS)

# Per cycle and design, the kernels write series[i, k, :] (float32): each metric's value
# in cycle k (warm-up cycles included), then the pendulum mass's largest distance from
# the cylinder axis [m] (the bore margin of the cycle is bore/2 minus it).
SERIES = (*METRIC_NAMES, "excursion")
N_SERIES = len(SERIES)
SERIES_BYTES = 4 * N_SERIES  # device memory a design takes per engine cycle of its series

# stats[i, :] (float64), from the series of design i over its evaluation window
# (kernels/series.py) and the integrator's counters:
MEAN, STD, SE = 0, 1, 2  # stats[i, 3 m + MEAN]: metric m's mean over the window, its
# standard deviation (ddof = 1) and the standard error of the mean (cycles correlated)


def stat_column(metric: str, which: int) -> int:
    """Column of stats holding ``which`` (MEAN, STD or SE) of a metric of METRIC_NAMES."""
    return 3 * METRIC_NAMES.index(metric) + which


S_BORE_MIN = 3 * N_METRICS  # smallest bore margin over the evaluation window [m]
S_CYCLES = S_BORE_MIN + 1  # evaluation cycles in the window
S_WARMUP = S_CYCLES + 1  # warm-up cycles before the window (the window's first cycle)
S_STATIONARY = S_WARMUP + 1  # 1 when the design was found stationary within its budget, else 0
S_EVALS = S_STATIONARY + 1  # force evaluations (corrector iterations) in all steps
S_MAXITER_STEPS = S_EVALS + 1  # steps that ended at max_iter without converging
S_STEPS = S_MAXITER_STEPS + 1  # steps integrated (warm-up, window and any cycle after it)
S_BRACKETED = S_STEPS + 1  # steps whose corrector stalled and was bracketed (converged or not)
N_STATS = S_BRACKETED + 1

# flags[i]
FLAG_OK = 0
FLAG_DIVERGED = 1  # a state became non-finite or |e| > DIVERGENCE_FACTOR * clearance
DIVERGENCE_FACTOR = 100.0

# history[i, record, field], written every `stride` steps when recording
HISTORY = (
    ("e_t", "m"),
    ("e_b", "m"),
    ("gamma", "rad"),
    ("e_t_d", "m/s"),
    ("e_b_d", "m/s"),
    ("gamma_d", "rad/s"),
    ("e_t_dd", "m/s^2"),
    ("e_b_dd", "m/s^2"),
    ("gamma_dd", "rad/s^2"),
    ("W_tT", "N"),
    ("W_tA", "N"),
    ("W_bT", "N"),
    ("W_bA", "N"),
    ("iterations", "1"),
)
H = {name: i for i, (name, _) in enumerate(HISTORY)}
N_HISTORY = len(HISTORY)
