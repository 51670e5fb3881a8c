#!/usr/bin/env python3
"""The peer measurement of docs/PERFORMANCE.md: the `seed` and `full-stop` drives with SciPy's
solve_ivp(method="LSODA"), set up as evsim sets them up.

Same model (the 9 states of evsim::model: q1 - q10, p11, x and six quadratures), same segments
with frozen modes, rtol = atol, the same 0.1 s output grid (t_eval), the brake's saturation
edges as terminal events with a restart at each, and the analytic Jacobian. Prints one line per
(scenario, rtol) with the median wall time over the repeats and the final state, to compare
with `evsim simulate --json`.

    pip install scipy numpy && python3 benches/scipy_lsoda.py [--repeats 5]
"""
import argparse
import json
import statistics
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

CB = 180.0 * 3600.0 / 48.0
Q10 = CB * 48.0
R = 0.0001 + 1.5
ALPHA, B, MASS, RT = 10.0, 0.1, 200.0, 0.3
MMIN, MMAX, TB, DELTA = 0.1, 10.0, 200.0, 1e-3
T = [0.0, 2.0, 12.0, 40.0, 50.0, 52.0, 54.0, 60.0, 62.0]
TH = [0.0, 0.0, 45.0, 45.0, 0.0, 0.0, -45.0, -45.0, 0.0]


def segments():
    for k in range(8):
        probe = TH[k] if TH[k] != 0 else TH[k + 1]
        yield T[k], T[k + 1], TH[k], TH[k + 1], (probe > 0) - (probe < 0)


def make_model(seg, consistent, nonpositive):
    t0, t1, th0, th1, sign = seg
    connected = sign > 0 if nonpositive else sign != 0
    brakes = sign < 0
    rate = (th1 - th0) / (t1 - t0)
    lo, hi = min(th0, th1), max(th0, th1)

    def ratio(t):
        th = min(max(th0 + (t - t0) * rate, lo), hi)
        return MMIN if th <= 0 else MMIN + (MMAX - MMIN) * th / 45.0

    def parts(t, y):
        m = ratio(t)
        ww = y[1] / (MASS * RT)
        wm = ww / m
        q1 = Q10 + y[0]
        e1 = (2 * Q10 - q1) / CB if consistent else q1 / CB
        i = (e1 - ALPHA * wm) / R if connected else 0.0
        phi = TB * min(max(ww / DELTA, -1.0), 1.0) if brakes else 0.0
        return m, ww, wm, i, phi

    def f(t, y):
        m, ww, wm, i, phi = parts(t, y)
        return [i, (ALPHA * i - B * wm) / (m * RT) - (B * ww + phi) / RT, y[1] / MASS,
                max(i, 0.0), max(-i, 0.0), i * i * R, B * wm * wm, B * ww * ww, phi * ww]

    def jac(t, y):
        m, ww, wm, i, phi = parts(t, y)
        dww = 1.0 / (MASS * RT)
        dwm = dww / m
        de1 = (-1.0 if consistent else 1.0) / CB
        didq, didp = (de1 / R, -ALPHA * dwm / R) if connected else (0.0, 0.0)
        dphi = TB / DELTA * dww if brakes and abs(ww) < DELTA else 0.0
        J = np.zeros((9, 9))
        pos, neg = float(i > 0), float(i < 0)
        J[0, 0], J[0, 1] = didq, didp
        J[1, 0] = ALPHA * didq / (m * RT)
        J[1, 1] = (ALPHA * didp - B * dwm) / (m * RT) - (B * dww + dphi) / RT
        J[2, 1] = 1.0 / MASS
        J[3, 0], J[3, 1] = pos * didq, pos * didp
        J[4, 0], J[4, 1] = -neg * didq, -neg * didp
        J[5, 0], J[5, 1] = 2 * i * R * didq, 2 * i * R * didp
        J[6, 1] = 2 * B * wm * dwm
        J[7, 1] = 2 * B * ww * dww
        J[8, 1] = dphi * ww + phi * dww
        return J

    events = []
    if brakes:
        for edge in (DELTA, -DELTA):
            ev = (lambda e: lambda t, y: y[1] / (MASS * RT) - e)(edge)
            ev.terminal = True
            events.append(ev)
    return f, jac, events


def drive(rtol, consistent, nonpositive):
    y = np.zeros(9)
    nfev = 0
    for seg in segments():
        f, jac, events = make_model(seg, consistent, nonpositive)
        t0, t1 = seg[0], seg[1]
        while t0 < t1:
            # The output grid inside the segment, and its end: sol.y[:, -1] must be y(t1).
            grid = 0.1 * np.arange(np.ceil(t0 / 0.1 - 1e-9), np.floor(t1 / 0.1 + 1e-9) + 1)
            grid = np.append(grid[(grid >= t0) & (grid < t1 - 1e-9)], t1)
            sol = solve_ivp(f, (t0, t1), y, method="LSODA", rtol=rtol, atol=rtol, jac=jac,
                            t_eval=grid, events=events or None)
            if sol.status < 0:
                raise RuntimeError(sol.message)
            nfev += sol.nfev
            if sol.status == 1:  # an event: restart at it
                fired = [k for k, e in enumerate(sol.t_events) if len(e)][0]
                te, y = sol.t_events[fired][0], sol.y_events[fired][0]
                # The edge just crossed is zero at the restart, which SciPy's root bracketing
                # cannot take: watch only the other edge from here (the drives never cross back).
                events = [e for k, e in enumerate(events) if k != fired]
                t0 = te
                continue
            y = sol.y[:, -1]
            t0 = t1
    return y, nfev


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rtols", default="1e-4,1e-6,1e-8,1e-10")
    args = ap.parse_args()
    for name, consistent, nonpositive in (("seed", False, False), ("full-stop", True, True)):
        for rtol in map(float, args.rtols.split(",")):
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                y, nfev = drive(rtol, consistent, nonpositive)
                times.append(time.perf_counter() - start)
            print(json.dumps({"scenario": name, "rtol": rtol, "median_s": statistics.median(times),
                              "min_s": min(times), "nfev": int(nfev), "net_charge_drawn_C": y[0],
                              "v": y[1] / MASS, "x": y[2]}))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
