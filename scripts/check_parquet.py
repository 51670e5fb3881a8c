#!/usr/bin/env python3
"""An independent reader for evsim's sweep tables: pyarrow reads the Parquet file and checks
it against the CSV evsim wrote beside it.

    check_parquet.py TABLE.parquet TABLE.csv [--runs N] [--same OTHER.parquet]
    check_parquet.py --venv        # make target/venv-pyarrow (pip install pyarrow), print its python

Checks: the schema (typed columns in evsim's order, a unit in the metadata of every column
with one, the sweep's provenance in the file metadata); the row count (and N if given); run
ids 0..N-1 in order, or one shard's; the CSV header (names with units in brackets); every
cell of every row, Parquet against CSV, exactly (floats to the bit). --same: every column but
the wall time equal, row for row, to OTHER (a sharded-and-merged sweep against the same sweep
run in one piece). Exits 1 with the first mismatch.
"""

import argparse
import csv
import math
import os
import struct
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(REPO, "target", "venv-pyarrow")

# evsim's columns after the inputs: (name, arrow type, unit or None).
STATUS = [("status", "string", None), ("error", "string", None)]
OUTPUTS = [
    ("final_t", "s"), ("final_speed", "m/s"), ("distance", "m"), ("final_battery_charge", "C"),
    ("v_max", "m/s"), ("t_v_max", "s"), ("charge_drawn", "C"), ("charge_regenerated", "C"),
    ("net_charge_drawn", "C"), ("energy_battery", "J"), ("peak_motor_current", "A"),
    ("peak_charging_current", "A"),
]
COUNTS = ["band_entries", "band_exits"]
STATS = ["steps", "rhs_evals", "jac_evals", "error_test_failures", "restarts"]
WALL = "wall_time"


def make_venv():
    python = os.path.join(VENV, "bin", "python")
    probe = [python, "-c", "import pyarrow"]
    if not (os.path.exists(python) and subprocess.run(probe, capture_output=True).returncode == 0):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True, stdout=sys.stderr)
        subprocess.run([python, "-m", "pip", "install", "--quiet", "pyarrow"], check=True,
                       stdout=sys.stderr)
    print(python)


class Mismatch(Exception):
    pass


def expect(cond, message):
    if not cond:
        raise Mismatch(message)


def bits(x):
    return struct.pack("<d", x)


def check_schema(schema):
    """The input columns' names, and the whole expected column list as (name, type, unit)."""
    meta = schema.metadata or {}
    for key in [b"evsim.fingerprint", b"evsim.total_runs", b"evsim.spec", b"evsim.version"]:
        expect(key in meta, f"file metadata lacks {key.decode()}")
    fields = list(schema)
    role = lambda f: (f.metadata or {}).get(b"evsim.role", b"").decode()
    expect(fields[0].name == "run" and str(fields[0].type) == "uint64" and not fields[0].nullable,
           f"first column is {fields[0]}, not run: uint64 not null")
    inputs = [f for f in fields[1:] if role(f) == "input"]
    for f in inputs:
        expect(str(f.type) in ("double", "int64", "string"), f"input {f.name} has type {f.type}")
    want = [("run", "uint64", None)]
    want += [(f.name, str(f.type), (f.metadata or {}).get(b"unit", b"").decode() or None)
             for f in inputs]
    want += STATUS
    want += [(n, "double", u) for n, u in OUTPUTS]
    want += [(n, "uint64", None) for n in COUNTS]
    want += [(n, "uint64", None) for n in STATS]
    want += [(WALL, "double", "s")]
    got = [(f.name, str(f.type), ((f.metadata or {}).get(b"unit") or b"").decode() or None)
           for f in fields]
    expect(got == want, f"columns differ from evsim's:\n  got  {got}\n  want {want}")
    return [f.name for f in inputs], want


def csv_cell(text, arrow_type, name, row):
    """The CSV text as the Parquet value it stands for (None for an empty cell)."""
    if text == "" and arrow_type != "string":
        return None
    if arrow_type == "double":
        return float(text)  # Rust writes the shortest exact form, and NaN, inf, -inf
    if arrow_type in ("uint64", "int64"):
        return int(text)
    return text


def same_value(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return bits(a) == bits(b) or (math.isnan(a) and math.isnan(b))
    return a == b


def check(parquet_path, csv_path, runs, same):
    import pyarrow.parquet as pq

    table = pq.read_table(parquet_path)
    inputs, columns = check_schema(table.schema)
    n = table.num_rows
    meta = table.schema.metadata
    total = int(meta[b"evsim.total_runs"])
    shard = meta.get(b"evsim.shard")
    if runs is not None:
        expect(n == runs, f"{n} rows, {runs} expected")
    ids = table.column("run").to_pylist()
    if shard is None:
        expect(ids == list(range(total)), "run ids are not 0..N-1 in order")
    else:
        i, k = map(int, shard.decode().split("/"))
        expect(ids == list(range(i, total, k)), f"run ids are not those of shard {i}/{k}")

    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    want_header = [name if unit is None else f"{name} [{unit}]" for name, _, unit in columns]
    expect(header == want_header, f"CSV header differs:\n  {header}\n  {want_header}")
    expect(len(body) == n, f"CSV has {len(body)} rows, Parquet {n}")
    data = {name: table.column(name).to_pylist() for name, _, _ in columns}
    for r, line in enumerate(body):
        expect(len(line) == len(columns), f"CSV row {r} has {len(line)} fields")
        for (name, arrow_type, _), text in zip(columns, line):
            want = data[name][r]
            got = csv_cell(text, arrow_type, name, r)
            if name == "error" and want is None:
                want = ""
            expect(same_value(got, want), f"row {r} (run {ids[r]}), {name}: CSV {text!r}, Parquet {want!r}")
    first = {name: data[name][0] for name in ["run", *inputs, "status", "v_max", "steps"]}
    print(f"check_parquet: {parquet_path}: {n} rows, {len(columns)} columns match the CSV; "
          f"first row {first}")

    if same is not None:
        other = pq.read_table(same)
        expect(other.schema.names == table.schema.names, f"{same} has other columns")
        expect(other.num_rows == n, f"{same} has {other.num_rows} rows, {parquet_path} {n}")
        for name in table.schema.names:
            if name == WALL:
                continue
            a, b = table.column(name).to_pylist(), other.column(name).to_pylist()
            for r, (x, y) in enumerate(zip(a, b)):
                expect(same_value(x, y), f"row {r}, {name}: {x!r} in {parquet_path}, {y!r} in {same}")
        print(f"check_parquet: {parquet_path} equals {same} row for row ({n} rows, wall time aside)")


def main():
    if sys.argv[1:] == ["--venv"]:
        make_venv()
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("parquet")
    p.add_argument("csv")
    p.add_argument("--runs", type=int)
    p.add_argument("--same")
    a = p.parse_args()
    try:
        check(a.parquet, a.csv, a.runs, a.same)
    except Mismatch as e:
        print(f"check_parquet: FAILED: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
