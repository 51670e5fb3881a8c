#!/usr/bin/env python3
"""Tables for docs/PERFORMANCE.md from one benchmark session.

    cargo bench --bench drive && cargo bench --bench wrapper_cost
    python3 benches/scipy_lsoda.py --repeats 7 > target/lsoda.jsonl
    python3 scripts/bench_report.py [--lsoda target/lsoda.jsonl] > target/perf-tables.md

Reads criterion's median estimates (target/criterion/**/new/estimates.json), asks the evsim
binary for the step and RHS counts of each configuration (deterministic), and prints Markdown.
"""
import argparse
import json
import os
import platform
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CRIT = os.path.join(ROOT, "target", "criterion")
EVSIM = os.path.join(ROOT, "target", "release", "evsim")
RTOLS = ["1e-4", "1e-6", "1e-8", "1e-10"]
BACKENDS = [("cvode-analytic-jac", "cvode", "analytic"), ("cvode-dq-jac", "cvode", "difference-quotient"), ("rk45", "rk45", None)]


def median_ns(*parts):
    path = os.path.join(CRIT, *parts, "new", "estimates.json")
    try:
        with open(path) as f:
            return json.load(f)["median"]["point_estimate"]
    except FileNotFoundError:
        return None


def counts(scenario, solver, rtol, jacobian, cycles=1):
    args = [EVSIM, "simulate", "--scenario", scenario, "--solver", solver, "--rtol", rtol, "--json", "--cycles", str(cycles)]
    if jacobian:
        args += ["--jacobian", jacobian]
    out = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
    s = out["stats"]
    return s["steps"], s["rhs_evals"] + s["ls_rhs_evals"], s["jac_evals"]


def fmt_t(ns):
    if ns is None:
        return "–"
    return f"{ns / 1e6:.3f} ms" if ns >= 1e6 else f"{ns / 1e3:.0f} µs"


def machine():
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lsoda", help="JSON lines from benches/scipy_lsoda.py")
    args = ap.parse_args()
    lsoda = {}
    if args.lsoda:
        with open(args.lsoda) as f:
            for line in f:
                r = json.loads(line)
                lsoda[(r["scenario"], f"{r['rtol']:.0e}".replace("e-0", "e-"))] = r["median_s"] * 1e9

    print(f"Machine: {machine()}.\n")
    for scenario in ["seed", "full-stop"]:
        print(f"#### `{scenario}` drive\n")
        print("| rtol | CVODE, analytic J | CVODE, DQ J | RK45 | faster | ratio | SciPy LSODA | LSODA / faster |")
        print("|---|---|---|---|---|---|---|---|")
        for rtol in RTOLS:
            cells, best = [], None
            for label, solver, jac in BACKENDS:
                t = median_ns(f"drive_{scenario}", label, rtol)
                st, rhs, je = counts(scenario, solver, rtol, jac)
                cells.append(f"{fmt_t(t)} ({st} st, {rhs} f, {je} J)" if solver == "cvode" else f"{fmt_t(t)} ({st} st, {rhs} f)")
                if t is not None and (best is None or t < best[1]):
                    best = (label, t)
            slower = max(t for t in (median_ns(f"drive_{scenario}", b[0], rtol) for b in BACKENDS) if t is not None)
            ls = lsoda.get((scenario, rtol))
            ratio_l = f"{ls / best[1]:.1f}×" if ls else "–"
            print(f"| {rtol} | {' | '.join(cells)} | {best[0]} | {slower / best[1]:.1f}× | {fmt_t(ls)} | {ratio_l} |")
        print()

    print("#### Wrapper cost: the seed drive through evsim's Rust path against plain C\n")
    print("| rtol | Rust (evsim) | plain C | Rust / C |")
    print("|---|---|---|---|")
    for rtol in RTOLS:
        r, c = median_ns("wrapper-cost_seed", "rust-evsim", rtol), median_ns("wrapper-cost_seed", "plain-c", rtol)
        ratio = f"{r / c:.3f}" if r and c else "–"
        print(f"| {rtol} | {fmt_t(r)} | {fmt_t(c)} | {ratio} |")
    print()

    print("#### Horizon scaling: `full-stop` repeated, rtol 1e-8\n")
    print("| backend | 1 cycle | 4 cycles | 16 cycles | 16 / 1 |")
    print("|---|---|---|---|---|")
    for label, solver, jac in BACKENDS:
        if label == "cvode-dq-jac":
            continue
        ts = [median_ns("horizon_full-stop-1e-8", label, str(c)) for c in (1, 4, 16)]
        ratio = f"{ts[2] / ts[0]:.2f}" if all(ts) else "–"
        print(f"| {label} | {' | '.join(fmt_t(t) for t in ts)} | {ratio} |")
    print()
    rhs = median_ns("rhs_ev-model")
    print(f"Right-hand side alone: {rhs:.1f} ns per evaluation." if rhs else "")


if __name__ == "__main__":
    sys.exit(main())
