"""Writing a map against computing it: the block CSV writer, numpy.savetxt, the PNG.

Computes a sampled stability map of ``n x n`` points (impedance, the lesson's
scenario, target stiffness x damping), then times, in the same run:

* ``compliant.io.csv.write_csv`` (one ``%`` per block of rows),
* the obvious alternative, ``numpy.savetxt`` with the same ``%.10g`` format
  (the text is checked to be identical),
* the map figure written as PNG,

and prints each against the time the map took to compute (the requirement
of issue 11: writing a map costs at most the time to compute it).

Run: ``python benchmarks/bench_csv.py [n]`` (default 600; 2000 is the
largest grid a sweep accepts).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from compliant.analysis.maps import parse_axis, stability_map
from compliant.io.csv import write_csv
from compliant.io.scenario import load
from compliant.models.parameters import Architecture
from compliant.report.figures import save_png
from compliant.report.map_figures import stability_map_figure

ROOT = Path(__file__).resolve().parents[1]


def main(n: int) -> None:
    sc = load(ROOT / "examples" / "lesson.toml")
    ax = parse_axis(f"target.stiffness=1e1:1e6:{n}:log", sc, "--x")
    ay = parse_axis(f"target.damping=0:2e3:{n}", sc, "--y")
    t0 = time.perf_counter()
    m = stability_map(sc, Architecture.IMPEDANCE, ax, ay, passive=False)
    t_map = time.perf_counter() - t0
    X, Y = np.meshgrid(ax.values, ay.values)
    table = np.column_stack([X.ravel(), Y.ravel(), m.stable.ravel(), m.value.ravel()])
    head = ["target.stiffness", "target.damping", "stable", m.value_name]
    with tempfile.TemporaryDirectory() as tmp:
        a, b = Path(tmp) / "a.csv", Path(tmp) / "b.csv"
        t0 = time.perf_counter()
        write_csv(a, head, table)
        t_csv = time.perf_counter() - t0
        t0 = time.perf_counter()
        np.savetxt(b, table, delimiter=",", header=",".join(head), comments="", fmt="%.10g")
        t_savetxt = time.perf_counter() - t0
        same = a.read_text() == b.read_text()
        t0 = time.perf_counter()
        save_png(stability_map_figure(m, sc.name), str(Path(tmp) / "map.png"))
        t_png = time.perf_counter() - t0
    print(f"grid {n} x {n} = {n * n:,} points")
    print(f"  compute map        {t_map:8.2f} s")
    print(f"  write_csv          {t_csv:8.2f} s  ({t_csv / t_map:.2f} x the map)")
    print(f"  numpy.savetxt      {t_savetxt:8.2f} s  ({t_savetxt / t_map:.2f} x the map)")
    print(f"  PNG figure         {t_png:8.2f} s  ({t_png / t_map:.2f} x the map)")
    print(f"  savetxt / write_csv = {t_savetxt / t_csv:.2f}; identical text: {same}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 600)
