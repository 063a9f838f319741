"""A real Oxford radar scan beside a simulated one at the same range settings.

    python benchmarks/real_vs_sim_figure.py [--real DIR] [--sim SEQ] [--out docs/images/real_vs_sim_scan.png]

Without ``--sim`` the simulated scan comes from a fresh sequence with the Oxford geometry (the
simulator's Navtech model, ``--radar navtech``, set to 3768 bins of 0.0438 m), the command it runs
is printed:

    hybrid simulate --out TMP --trajectory procedural:40 --weather sunny --seed 3 --radar navtech \\
        --set sim.radar.range_res_m=0.0438 --set sim.radar.range_bins=3768

The figure: both scans as cartesian images of the same window (+-80 m at 0.2 m/px, bins averaged
to the pixel as the front ends see them, one grey scale for both), their range profiles (mean
power per range bin over all azimuths) and their power histograms (uint8, as stored). Printed:
the statistics the docs quote (noise floor = median power, its spread, the share of bins well
above it, the top percentiles, saturation).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.data.layouts import open_recording  # noqa: E402
from hybrid.data.layouts.base import average_bins  # noqa: E402
from hybrid.data.radar import RadarScan, polar_to_cartesian  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_REAL = REPO / ".." / "shared" / "real-radar" / "oxford-robotcar-tiny"
DEFAULT_OUT = REPO / "docs" / "images" / "real_vs_sim_scan.png"
WINDOW_M = 80.0  # half side of the cartesian window
CART_RES_M = 0.2
SIM_ARGS = ["--trajectory", "procedural:40", "--weather", "sunny", "--seed", "3", "--radar", "navtech",
            "--set", "sim.radar.range_res_m=0.0438", "--set", "sim.radar.range_bins=3768"]


def simulate(tmp: Path) -> Path:
    cmd = [sys.executable, "-m", "hybrid", "-q", "simulate", "--out", str(tmp)] + SIM_ARGS
    print("$", " ".join(["hybrid", "simulate", "--out", str(tmp)] + SIM_ARGS), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)
    return next(p for p in tmp.iterdir() if p.is_dir())


def stats(scan: RadarScan) -> dict[str, float]:
    """Power statistics of a polar scan beyond 2.5 m (uint8 units)."""
    p = scan.power[:, scan.ranges_m >= 2.5].astype(float)
    floor = float(np.median(p))
    mad = float(np.median(np.abs(p - floor)))
    return {"floor": floor, "mad": mad, "above_floor_20": float(np.mean(p > floor + 20)),
            "p99": float(np.percentile(p, 99)), "p99.9": float(np.percentile(p, 99.9)),
            "max": float(p.max()), "saturated": float(np.mean(p >= 255)),
            "zero": float(np.mean(p == 0))}


def range_profile(scan: RadarScan, bin_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(range [m], mean power) in ``bin_m`` range cells."""
    factor = max(1, int(round(bin_m / scan.range_res_m)))
    avg = average_bins(scan, factor)
    return avg.ranges_m, avg.power.astype(float).mean(axis=0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", type=Path, default=DEFAULT_REAL)
    parser.add_argument("--sim", type=Path, default=None, help="a simulated sequence folder")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    real_rec = open_recording(args.real, "oxford")
    real = real_rec.load(0)
    with tempfile.TemporaryDirectory() as tmp:
        sim_root = args.sim if args.sim is not None else simulate(Path(tmp))
        sim_rec = open_recording(sim_root, "boreas")
        sim = sim_rec.load(len(sim_rec) // 2)
    scans = {"real (Oxford Radar RobotCar)": real, f"simulated (--radar navtech, {sim.num_bins} x "
             f"{sim.range_res_m} m)": sim}
    px = int(round(2 * WINDOW_M / CART_RES_M))
    images = {k: polar_to_cartesian(average_bins(s, max(1, int(round(CART_RES_M / s.range_res_m)))),
                                    px, CART_RES_M) for k, s in scans.items()}
    vmax = max(float(np.percentile(im, 99.9)) for im in images.values())

    fig, axes = plt.subplots(2, 2, figsize=(10, 9.2), gridspec_kw={"height_ratios": [1.25, 1]})
    extent = (-WINDOW_M, WINDOW_M, -WINDOW_M, WINDOW_M)
    for ax, (name, im) in zip(axes[0], images.items()):
        ax.imshow(im, cmap="gray", vmin=0, vmax=vmax, extent=extent, interpolation="nearest")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("y right [m]")
        ax.set_ylabel("x forward [m]")
    for name, scan in scans.items():
        r, prof = range_profile(scan)
        axes[1, 0].plot(r, prof, lw=1, label=name.split(" (")[0])
        axes[1, 1].hist(scan.power[:, scan.ranges_m >= 2.5].ravel(), bins=np.arange(257) - 0.5,
                        histtype="step", log=True, label=name.split(" (")[0])
    axes[1, 0].set(xlabel="range [m]", ylabel="mean power (uint8)", title="range profile (1 m cells)")
    axes[1, 1].set(xlabel="power (uint8)", ylabel="bins", title="power histogram (beyond 2.5 m)")
    for ax in axes[1]:
        ax.legend(fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"one scan each, cartesian +-{WINDOW_M:.0f} m at {CART_RES_M} m/px, one grey scale "
                 f"(0..{vmax:.2f} of full power)", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=72)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KB)")
    print(f"{'scan':<12}" + "".join(f"{k:>15}" for k in stats(real)))
    for name, scan in scans.items():
        print(f"{name.split(' (')[0]:<12}" + "".join(f"{v:>15.4g}" for v in stats(scan).values()))
    for name, scan in scans.items():
        r, prof = range_profile(scan, 10.0)
        print(f"profile {name.split(' (')[0]:<10} (10 m cells from {r[0]:.0f} m): "
              + " ".join(f"{v:.0f}" for v in prof[:17]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
