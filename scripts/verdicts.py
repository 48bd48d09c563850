"""Print the README's table of example verdicts, from `compliant choose` itself.

Run: ``python scripts/verdicts.py`` and paste the table into README.md.
"""

from __future__ import annotations

from pathlib import Path

from compliant.choose.recommend import choose
from compliant.io.scenario import load

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    print("| example | hardware | decision flow | verdict | tuned target (M_d, D_d, K_d) |")
    print("| --- | --- | --- | --- | --- |")
    for path in sorted((ROOT / "examples").glob("*.toml")):
        if path.name.startswith("arm_"):  # arm scenarios: per axis, see docs/arms.md
            continue
        sc = load(path)
        c = choose(sc)
        if c.recommendation == "none":
            target = "-"
        else:
            p = c.candidates[c.ranking[0]].to_dict()["parameters"]
            target = f"{p['mass']:.3g} kg, {p['damping']:.3g} N s/m, {p['stiffness']:.3g} N/m"
        hw = f"{sc.robot.interface.value}, sensor {sc.force_sensor.kind.value}"
        print(
            f"| `{path.name}` | {hw} | {' → '.join(c.flow.nodes[-2:])} | "
            f"**{c.recommendation}** | {target} |"
        )


if __name__ == "__main__":
    main()
