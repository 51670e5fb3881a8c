#!/usr/bin/env python3
"""An independent reference for `evsim cycle`: the `city-ev` vehicle and its driver on a drive
cycle, written from docs/MODEL.md §11 (and §8.5's OCV interpolant) and integrated with SciPy's
solve_ivp, then compared figure by figure with `evsim cycle --json`.

    cycle_reference.py --venv                 # make target/venv-scipy (pip install scipy), print its python
    target/venv-scipy/bin/python scripts/cycle_reference.py [--cycle udds] [--rtol 1e-11]
        [--method DOP853] [--evsim target/release/evsim] [--run auto:1e-10 ...] [--markdown FILE]

What is shared with evsim is only the specification and the data files (the trace CSV, the
OCV table): the equations, the mode logic, the integrator, the event location and the books
are all this file's. The run restarts solve_ivp at every trace sample (the reference speed's
corners) and at every mode switch; every switch of §11.4's table is a terminal event with its
direction, and the new mode is decided on the crossed side of the root (the first time past
SciPy's located root where the function has changed sign), as §7's frozen-mode semantics ask.
All 15 entries (4 states, 11 books) are integrated with rtol and an absolute tolerance of
rtol times each entry's scale.

Prints a table: every figure of evsim's JSON summary, SciPy's value and the relative difference
for each evsim run asked for (--run SOLVER:RTOL, repeatable); exits 1 if a figure of energy,
SOC or distance of the first run differs by more than --tolerance (default 1e-6). The trace
miss (RMS and max) is reported apart: see MISS below.
"""

import argparse
import bisect
import csv
import json
import math
import os
import platform
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(REPO, "target", "venv-scipy")


def make_venv():
    python = os.path.join(VENV, "bin", "python")
    probe = [python, "-c", "import scipy, numpy"]
    if not (os.path.exists(python) and subprocess.run(probe, capture_output=True).returncode == 0):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True, stdout=sys.stderr)
        subprocess.run([python, "-m", "pip", "install", "--quiet", "scipy", "numpy"], check=True,
                       stdout=sys.stderr)
    print(python)


# ---- city-ev (MODEL.md §11.2) -------------------------------------------------------------
MASS, RT = 1200.0, 0.3
GRAV, CRR, CDA, RHO = 9.81, 0.009, 0.65, 1.2
ROLL = CRR * MASS * GRAV            # N, while the reference moves (§11.3) and while the car does
AERO = 0.5 * RHO * CDA              # kg/m
Q = 50.0 * 3600.0                   # C
SOC0, R0, R1, C1 = 0.9, 0.077, 0.115, 261.0
ALPHA, RA, BF = 0.5, 0.03, 0.001    # N·m/A, Ω, N·m·s
MMIN, MMAX = 0.15, 1.2
I_T, I_R, P_ACC = 450.0, 300.0, 60e3
TB = 4000.0
KP, KI = 4.0, 4.0
R_LOOP = R0 + RA
SERIES, TABLE_SERIES = 96, 13       # the nmc-13s table's volts scaled to 96 cells


# ---- the OCV: Fritsch–Carlson monotone cubic (MODEL.md §8.5) ------------------------------
def read_ocv():
    soc, volts = [], []
    with open(os.path.join(REPO, "data", "ocv", "nmc-13s.csv")) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#") or line.startswith("soc"):
                continue
            s, u = line.split(",")
            soc.append(float(s))
            volts.append(float(u) * SERIES / TABLE_SERIES)
    return soc, volts


def fritsch_carlson(x, y):
    """Slopes: the mean of the neighbouring secants (0 where they differ in sign), the end
    secants at the ends; then, interval by interval from the left, (d_k, d_k+1)/secant scaled
    into the circle of radius 3."""
    n = len(x)
    sec = [(y[k + 1] - y[k]) / (x[k + 1] - x[k]) for k in range(n - 1)]
    d = [0.0] * n
    d[0], d[-1] = sec[0], sec[-1]
    for k in range(1, n - 1):
        d[k] = 0.0 if sec[k - 1] * sec[k] <= 0 else 0.5 * (sec[k - 1] + sec[k])
    for k in range(n - 1):
        if sec[k] == 0:
            d[k] = d[k + 1] = 0.0
            continue
        a, b = d[k] / sec[k], d[k + 1] / sec[k]
        r2 = a * a + b * b
        if r2 > 9:
            tau = 3 / math.sqrt(r2)
            d[k], d[k + 1] = tau * a * sec[k], tau * b * sec[k]
    return d


OCV_X, OCV_Y = read_ocv()
OCV_D = fritsch_carlson(OCV_X, OCV_Y)


def ocv(s):
    if not (OCV_X[0] <= s <= OCV_X[-1]):
        raise ValueError(f"SOC {s} left the OCV table")
    k = min(max(bisect.bisect_right(OCV_X, s), 1), len(OCV_X) - 1) - 1
    h = OCV_X[k + 1] - OCV_X[k]
    u = (s - OCV_X[k]) / h
    return ((2 * u**3 - 3 * u**2 + 1) * OCV_Y[k] + (u**3 - 2 * u**2 + u) * h * OCV_D[k]
            + (-2 * u**3 + 3 * u**2) * OCV_Y[k + 1] + (u**3 - u**2) * h * OCV_D[k + 1])


def check_ocv_against_scipy():
    """The scalar Hermite evaluation above against SciPy's CubicHermiteSpline."""
    import numpy as np
    from scipy.interpolate import CubicHermiteSpline
    spline = CubicHermiteSpline(OCV_X, OCV_Y, OCV_D)
    for s in np.linspace(OCV_X[0], OCV_X[-1], 1001):
        assert abs(ocv(s) - float(spline(s))) <= 1e-12 * abs(ocv(s)), s


# ---- the trace (MODEL.md §11.1) -----------------------------------------------------------
def read_trace(name):
    path = name if os.path.exists(name) else os.path.join(REPO, "data", "cycles", name + ".csv")
    t, v, g = [], [], []
    with open(path) as f:
        for row in csv.DictReader(f):
            t.append(float(row["cycSecs"]))
            v.append(float(row["cycMps"]))
            g.append(float(row.get("cycGrade", 0) or 0))
    return t, v, g


# ---- the driver model (MODEL.md §11.3) ----------------------------------------------------
# Modes: ("held",), ("launch", sat), ("ratio", sat), ("top",), ("brake", full, cap) with cap
# None (regeneration covers the demand), "limit", "accept" or "emf".
HELD = ("held",)


class Piece:
    """One interval between trace samples: the reference is linear on it."""

    def __init__(self, trace, k):
        t, v, g = trace
        self.t0, self.v0 = t[k], v[k]
        self.a_ref = (v[k + 1] - v[k]) / (t[k + 1] - t[k])
        self.rolling_ff = max(v[k], v[k + 1]) > 0
        self.grade = MASS * GRAV * g[k] / math.sqrt(1 + g[k] ** 2)

    def static_force(self):
        return ROLL + self.grade


def point(t, y, mode, pc):
    """Every quantity of §11.3 at (t, y) in `mode` (a dict)."""
    held = mode[0] == "held"
    v = 0.0 if held else y[1] / MASS
    ww = v / RT
    soc = SOC0 - y[0] / Q
    u_oc = ocv(soc)
    e = u_oc - y[2]
    v_ref = max(pc.v0 + pc.a_ref * (t - pc.t0), 0.0)
    f_ff = MASS * pc.a_ref + (ROLL if pc.rolling_ff else 0.0) + AERO * v_ref**2 + pc.grade
    f_d = f_ff + MASS * (KP * (v_ref - v) + KI * y[3])

    def i_u(m):
        return (e - ALPHA * ww / m) / R_LOOP

    def i_need(m):
        return f_d * m * RT / ALPHA

    p = {"v": v, "ww": ww, "v_ref": v_ref, "f_d": f_d, "soc": soc, "ocv": u_oc, "e": e,
         "i_u_min": i_u(MMIN), "i_u_max": i_u(MMAX), "brake": 0.0, "t_req": 0.0}
    direct = False
    kind = mode[0]
    if kind == "held":
        m, i_a = MMIN, 0.0
    elif kind == "launch":
        m = MMIN
        p["i_need"] = i_need(MMIN)
        p["m_free"] = MMIN
        i_a = I_T if mode[1] else p["i_need"]
    elif kind == "ratio":
        if mode[1]:
            m = ALPHA * ww / (e - R_LOOP * I_T)
        else:
            disc = e * e - 4 * ww * f_d * R_LOOP * RT
            m = math.inf if disc < 0 else 2 * ALPHA * ww / (e + math.sqrt(disc))
        p["m_free"] = m
        p["i_need"] = i_need(m)
        m = min(max(m, MMIN), MMAX)
        i_a, direct = i_u(m), True
    elif kind == "top":
        m = MMAX
        p["i_need"] = i_need(MMAX)
        p["m_free"] = MMAX
        i_a, direct = i_u(MMAX), True
    else:  # brake
        full, cap = mode[1], mode[2]
        t_req = TB if full else max(-f_d * RT, 0.0)
        p["t_req"] = t_req
        e_m = ALPHA * ww / MMIN
        disc = e_m * e_m - 4 * RA * P_ACC
        p["disc"] = disc
        p["i_gen"] = 2 * P_ACC / (e_m + math.sqrt(disc)) if disc >= 0 else e_m / (2 * RA)
        p["i_need"] = t_req * MMIN / ALPHA
        regen = {None: p["i_need"], "limit": I_R}.get(cap, p["i_gen"])
        p["brake"] = t_req - ALPHA * regen / MMIN
        m, i_a = MMIN, -regen
    wm = ww / m
    p["m"], p["wm"], p["i_a"] = m, wm, i_a
    if direct or i_a == 0.0:
        i_b = i_a
    else:  # the converter: lossless, (e − R0 i_b) i_b = (α ω_m + R_a i_a) i_a (§8.6)
        power = (ALPHA * wm + RA * i_a) * i_a
        disc = e * e - 4 * R0 * power
        if disc < 0:
            raise ValueError(f"the battery cannot deliver {power} W")
        i_b = 2 * power / (e + math.sqrt(disc))
    p["i_b"] = i_b
    p["f_road"] = 0.0 if held else ROLL + AERO * v * abs(v) + pc.grade
    p["pdot"] = 0.0 if held else (((ALPHA * i_a - BF * wm) / m - BF * ww - p["brake"]) / RT
                                  - p["f_road"])
    return p


def frozen(mode):
    """The controller's integrator stops (anti-windup) when saturated, at the top, at full
    brake and while held."""
    return (mode[0] in ("held", "top") or (mode[0] in ("launch", "ratio") and mode[1])
            or (mode[0] == "brake" and mode[1]))


def rhs(t, y, mode, pc):
    p = point(t, y, mode, pc)
    i_b, wm, ww = p["i_b"], p["wm"], p["ww"]
    return [
        i_b,
        p["pdot"],
        i_b / C1 - y[2] / (R1 * C1),
        0.0 if frozen(mode) else p["v_ref"] - p["v"],
        # books: distance, OCV out/in, armature, friction, brake, road, R0, RC, braking, miss²
        p["v"],
        p["ocv"] * max(i_b, 0.0),
        p["ocv"] * max(-i_b, 0.0),
        RA * p["i_a"] ** 2,
        BF * (wm * wm + ww * ww),
        p["brake"] * ww,
        p["f_road"] * p["v"],
        R0 * i_b * i_b,
        y[2] ** 2 / R1,
        (p["brake"] - ALPHA * p["i_a"] / p["m"]) * ww if mode[0] == "brake" else 0.0,
        (p["v_ref"] - p["v"]) ** 2,
    ]


def roots(mode):
    """The active root functions of §11.4 as (name, function of the point, direction)."""
    kind = mode[0]
    if kind == "held":
        return [("release", lambda p, pc: p["f_d"] - pc.static_force(), +1)]
    stop = ("stop", lambda p, pc: p["v"], -1)
    if kind in ("launch", "ratio"):
        sat = mode[1]
        if sat:
            edge = lambda p, pc: p["i_u_min"] - I_T
        else:
            edge = lambda p, pc: p["i_u_min"] - p["f_d"] * MMIN * RT / ALPHA
        r = [stop, ("demand", lambda p, pc: p["f_d"], -1), ("launch-edge", edge, 0),
             ("traction-limit", lambda p, pc: I_T - p["i_need"], +1 if sat else -1)]
        if kind == "ratio" and not sat:
            r.append(("top-edge", lambda p, pc: MMAX - p["m_free"], -1))
        return r
    if kind == "top":
        return [stop, ("demand", lambda p, pc: p["f_d"], -1),
                ("top-edge", lambda p, pc: p["i_u_max"] - p["i_need"], +1)]
    full, cap = mode[1], mode[2]
    r = [stop]
    if not full:
        r.append(("demand", lambda p, pc: p["f_d"], +1))
    r.append(("full-brake", lambda p, pc: TB + p["f_d"] * RT, +1 if full else -1))
    if cap is None:
        r.append(("cover-limit", lambda p, pc: I_R - p["i_need"], -1))
        r.append(("cover-gen", lambda p, pc: p["i_gen"] - p["i_need"], -1))
    else:
        if cap == "limit":
            r.append(("cover", lambda p, pc: I_R - p["i_need"], +1))
        else:
            r.append(("cover", lambda p, pc: p["i_gen"] - p["i_need"], +1))
        r.append(("cap-switch", lambda p, pc: p["i_gen"] - I_R, -1 if cap == "limit" else +1))
        if cap != "limit":
            r.append(("accept-edge", lambda p, pc: p["disc"], 0))
    return r


def decide(t, y, held, pc):
    """The mode the state implies (§11.3): a piece starts in it, and every event re-decides."""
    stopped = held or y[1] <= 0
    p = point(t, y, HELD if stopped else ("launch", False), pc)
    if stopped and p["f_d"] - pc.static_force() <= 0:
        return HELD
    f = p["f_d"]
    if f > 0:
        p = point(t, y, ("launch", False), pc)
        if p["i_u_min"] - min(p["i_need"], I_T) > 0:
            return ("launch", p["i_need"] >= I_T)
        p = point(t, y, ("ratio", False), pc)
        if not p["i_need"] < I_T:
            return ("ratio", True)
        if p["m_free"] >= MMAX:
            return ("top",)
        return ("ratio", False)
    full = TB + f * RT <= 0
    p = point(t, y, ("brake", full, None), pc)
    gen = "accept" if p["disc"] >= 0 else "emf"
    cap = "limit" if I_R <= p["i_gen"] else gen
    cap_value = I_R if cap == "limit" else p["i_gen"]
    return ("brake", full, cap if cap_value < p["i_need"] else None)


def crossed(direction, before, after):
    """Whether `after` lies on the crossed side (or on the root) of a crossing from `before`."""
    if direction > 0:
        return after >= 0
    if direction < 0:
        return after <= 0
    return after == 0 or (after > 0) != (before > 0)


def run(trace, rtol, method):
    import numpy as np
    from scipy.integrate import solve_ivp

    t_tr = trace[0]
    n_pieces = len(t_tr) - 1
    scale = np.array([Q * 0.2, MASS * 30, 10.0, 1.0, 1e4] + [3.6e6] * 9 + [1.0])
    atol = rtol * scale
    y = np.zeros(15)
    mode = HELD
    grid = [t_tr[0] + 0.1 * n for n in range(int((t_tr[-1] - t_tr[0]) / 0.1 + 1e-9) + 1)]
    gi = 0
    miss_max = 0.0
    wm_max = 0.0
    n_events = 0
    n_steps = 0
    n_restarts = 0
    samples = []

    def look(t, yy, mode, pc):
        nonlocal miss_max, wm_max
        p = point(t, yy, mode, pc)
        miss_max = max(miss_max, abs(p["v_ref"] - p["v"]))
        wm_max = max(wm_max, abs(p["wm"]))
        return p

    for k in range(n_pieces):
        pc = Piece(trace, k)
        ta, tb = t_tr[k], t_tr[k + 1]
        mode = decide(ta, y, mode == HELD, pc)
        t = ta
        while True:
            active = roots(mode)
            evs = []
            for name, g, direction in active:
                def ev(tt, yy, g=g, mode=mode):
                    return g(point(tt, yy, mode, pc), pc)
                ev.terminal = True
                ev.direction = direction
                evs.append(ev)
            fun = lambda tt, yy, mode=mode: rhs(tt, yy, mode, pc)
            sol = solve_ivp(fun, (t, tb), y, method=method, rtol=rtol, atol=atol, events=evs,
                            dense_output=True)
            n_restarts += 1
            if sol.status < 0:
                raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
            n_steps += len(sol.t) - 1
            t_end = sol.t[-1]
            for ts in sol.t[1:]:
                look(ts, sol.sol(ts), mode, pc)
            if sol.status == 1:
                # The earliest event; the restart point is the first time past SciPy's root
                # where its function has the crossed sign (evsim's bracket end, §7).
                fired = [(te[0], j) for j, te in enumerate(sol.t_events) if len(te)]
                te, j = min(fired)
                name, g, direction = active[j]
                g_of = lambda tt: g(point(tt, sol.sol(tt), mode, pc), pc)
                t_lo = sol.t[-2] if len(sol.t) > 1 else t
                g_lo = g_of(t_lo)
                tt, step = te, abs(te) * 2.3e-16 + 1e-300
                for _ in range(200):
                    if crossed(direction, g_lo, g_of(tt)):
                        break
                    tt = te + step
                    step *= 2
                else:
                    raise RuntimeError(f"no crossing of {name} past t = {te}")
                t_end = tt
            # Grid samples on this stretch, in this mode.
            while gi < len(grid) and grid[gi] <= t_end + 1e-12:
                tg = min(grid[gi], t_end)
                p = look(tg, sol.sol(tg), mode, pc)
                samples.append((grid[gi], p["v"]))
                gi += 1
            y = np.array(sol.sol(t_end)) if sol.status == 1 else sol.y[:, -1].copy()
            t = t_end
            if sol.status != 1:
                break
            n_events += 1
            if active[j][0] == "stop":
                y[1] = 0.0
                mode = decide(t, y, True, pc)
            else:
                mode = decide(t, y, mode == HELD, pc)
            if t >= tb:
                break
    return y, miss_max, wm_max, samples, {"steps": n_steps, "restarts": n_restarts,
                                          "events": n_events}


def band_outside(trace, samples):
    t_tr, v_tr, _ = trace

    def speed_at(t):
        if t <= t_tr[0]:
            return v_tr[0]
        if t >= t_tr[-1]:
            return v_tr[-1]
        k = bisect.bisect_right(t_tr, t) - 1
        return v_tr[k] + (v_tr[k + 1] - v_tr[k]) * (t - t_tr[k]) / (t_tr[k + 1] - t_tr[k])

    out = 0
    for t, v in samples:
        a, b = t - 1.0, t + 1.0
        vals = [speed_at(a), speed_at(b)] + [vk for tk, vk in zip(t_tr, v_tr) if a <= tk <= b]
        lo, hi = max(min(vals) - 0.89408, 0.0), max(vals) + 0.89408
        out += not (lo <= v <= hi)
    return out / len(samples)


def figures(trace, y, miss_max, wm_max, samples):
    wh = 1 / 3600
    (dist, out, inn, arm, fric, brk, road, r0, rc, braking, miss2) = y[4:15]
    net = out - inn
    t_tr, v_tr, _ = trace
    ke = y[1] ** 2 / (2 * MASS)
    accounted = ke + arm + fric + brk + road + r0 + rc + 0.5 * C1 * y[2] ** 2
    cyc_dist = sum(0.5 * (v_tr[k] + v_tr[k + 1]) * (t_tr[k + 1] - t_tr[k])
                   for k in range(len(t_tr) - 1))
    return {
        "energy_out_wh": out * wh,
        "energy_regen_wh": inn * wh,
        "energy_net_wh": net * wh,
        "wh_per_km": net * wh / (dist / 1000),
        "braking_wh": braking * wh,
        "regen_share": inn / braking,
        "final_soc": SOC0 - y[0] / Q,
        "miss_rms": math.sqrt(miss2 / (t_tr[-1] - t_tr[0])),
        "miss_max": miss_max,
        "outside_band": band_outside(trace, samples),
        "distance": dist,
        "cycle_distance": cyc_dist,
        "balance_residual_j": net - accounted,
        "balance_relative": (net - accounted) / out,
        "max_motor_speed": wm_max,
    }


# The figures the acceptance is on. The trace miss is kept apart: it is a difference of ~1e-4
# m/s between speeds of ~10 m/s, so a solver's relative error on it is about v / e ~ 1e5 times
# its error on the speed (rtol 1e-10 on the momentum gives ~1e-5 on the miss).
ACCEPT = ["energy_out_wh", "energy_regen_wh", "energy_net_wh", "wh_per_km", "braking_wh",
          "regen_share", "final_soc", "distance", "cycle_distance"]
MISS = ["miss_rms", "miss_max"]
# Maxima over samples (the 0.1 s grid and each side's step ends): they depend on where each
# side steps; and figures that are 0 on both sides or a residual (compared absolutely).
OTHER = ["max_motor_speed", "outside_band", "balance_residual_j", "balance_relative"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--venv", action="store_true")
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--rtol", type=float, default=1e-11)
    ap.add_argument("--method", default="DOP853")
    ap.add_argument("--evsim", default=os.path.join(REPO, "target", "release", "evsim"))
    ap.add_argument("--run", action="append", metavar="SOLVER:RTOL",
                    help="an evsim run to compare (repeatable; default auto:1e-10); the first "
                         "is the one the exit status judges")
    ap.add_argument("--tolerance", type=float, default=1e-6)
    ap.add_argument("--markdown", help="also write the tables as Markdown to this file")
    a = ap.parse_args()
    if a.venv:
        make_venv()
        return 0
    import numpy
    import scipy
    check_ocv_against_scipy()
    trace = read_trace(a.cycle)
    t0 = time.perf_counter()
    y, miss_max, wm_max, samples, counts = run(trace, a.rtol, a.method)
    wall = time.perf_counter() - t0
    ref = figures(trace, y, miss_max, wm_max, samples)
    runs = []
    for spec in a.run or ["auto:1e-10"]:
        solver, rtol = spec.split(":")
        cmd = [a.evsim, "cycle", "--cycle", a.cycle, "--solver", solver, "--rtol", rtol, "--json"]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        runs.append((f"{solver} {rtol}", json.loads(out)))

    def rel(e, r):
        return abs(e - r) / abs(r) if r != 0 else abs(e - r)

    head = "| figure | SciPy | evsim " + runs[0][0] + " | " + " | ".join(
        f"rel. diff. {name}" for name, _ in runs) + " |"
    lines = [
        f"`evsim cycle --cycle {a.cycle} --json` against SciPy {scipy.__version__} "
        f"solve_ivp({a.method}, rtol {a.rtol:g}, atol rtol x scale) with NumPy "
        f"{numpy.__version__}, Python {platform.python_version()}, from "
        f"scripts/cycle_reference.py: {counts['restarts']} integrations "
        f"({len(trace[0]) - 1} trace pieces, {counts['events']} events), {counts['steps']} "
        f"steps, {wall:.0f} s.",
        "",
        head,
        "|---|---|---|" + "---|" * len(runs),
    ]
    worst = [0.0] * len(runs)
    for group in (ACCEPT, MISS, OTHER):
        for key in group:
            r = ref[key]
            diffs = [rel(ev[key], r) for _, ev in runs]
            if group is ACCEPT:
                worst = [max(w, d) for w, d in zip(worst, diffs)]
            name = key if group is ACCEPT else f"{key} *"
            if key.startswith("balance"):  # each side's own closure: values, not differences
                cells = [f"({ev[key]:.1e})" for _, ev in runs]
            else:
                cells = [f"{d:.1e}" for d in diffs]
            lines.append(f"| {name} | {r:.12g} | {runs[0][1][key]:.12g} | "
                         + " | ".join(cells) + " |")
    lines += ["", "Largest relative difference of the unstarred figures: " + ", ".join(
        f"{w:.1e} ({name})" for w, (name, _) in zip(worst, runs))
        + f"; tolerance {a.tolerance:g}. Counts (steps, restarts, events): SciPy "
        f"{counts['steps']}, {counts['restarts']}, {counts['events']}; " + "; ".join(
        f"{name} {ev['stats']['steps']}, {ev['stats']['restarts']}, {ev['events']}"
        for name, ev in runs) + "."]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(text)
    return 0 if worst[0] <= a.tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
