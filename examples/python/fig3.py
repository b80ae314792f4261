"""The paper's Fig. 3 from Python: BLF against QLF with the target on a
straight line (preset ``paper-straight``).

(a) BLF and (b) QLF: each edge's distance with its bounds dashed, and each
agent's distance to the target with its standoff dotted. (c) BLF and (d)
QLF: the agents' and the target's paths.

    pip install . matplotlib
    python examples/python/fig3.py --out fig3.png
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import cordon  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="fig3.png", help="image to write (PNG, SVG or PDF by its extension)")
    ap.add_argument("--scenario", default="paper-straight", help="scenario file or preset")
    args = ap.parse_args()

    sc = cordon.load(args.scenario)
    runs = {law: cordon.run(sc, law=law) for law in ("blf", "qlf")}
    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    for col, (law, r) in enumerate(runs.items()):
        ts, s = r.timeseries, r.summary
        ax = axes[0][col]
        for e in s["edges"]:
            a, b = e["between"]
            line = ax.plot(ts["t"], ts[f"d_{a}-{b}"], label=f"{a}-{b}")[0]
            for bound in (e["lower"], e["upper"]):
                ax.axhline(bound, color=line.get_color(), ls="--", lw=0.8)
        for ag in s["agents"]:
            line = ax.plot(ts["t"], ts[f"{ag['id']}_dT"], label=f"{ag['id']}-T")[0]
            ax.axhline(ag["standoff"], color=line.get_color(), ls=":", lw=0.8)
        verdict = "bounds violated" if s["bounds_violated"] else "bounds kept"
        ax.set(title=f"({'ab'[col]}) {law.upper()}: distances ({verdict})", xlabel="t (s)", ylabel="distance (m)")
        ax.legend(fontsize=7, ncol=2)
        ax = axes[1][col]
        ax.plot(ts["target_x"], ts["target_y"], "k--", label="T")
        for ag in s["agents"]:
            k = ag["id"]
            ax.plot(ts[f"{k}_x"], ts[f"{k}_y"], label=k)
        order = "order kept" if s["cyclic_order_preserved"] else "order changed"
        ax.set(title=f"({'cd'[col]}) {law.upper()}: trajectories ({order})", xlabel="x (m)", ylabel="y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
    fig.suptitle(f"{sc.name}: BLF against QLF")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
