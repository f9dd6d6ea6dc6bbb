"""Regenerate Fig. 2.12: the coupled piecewise-linear tire characteristics.

(a) longitudinal force F_x vs slip ratio lambda_s for several side-slip ratios
lambda_gamma; (b) lateral force F_y vs side-slip ratio lambda_gamma for several
slip ratios lambda_s.  Coupled model (2.28) with (2.61)-(2.62) and the Sec. 2.6.1
constants (k_0x = 30000 N, k_0y = 24000 N, a_1 = -5/3, a_2 = -2, a_3 = 10,
lambda_sm0 = 0.15, lambda_max = 0.5, alpha_x = 0.8, lambda_gm0 = 0.11,
x_max = 1, alpha_y = 0.9).  The text does not list the family values of the
figure; we use lambda_gamma in {0, 0.05, 0.1, 0.2} and lambda_s in
{0, 0.02, 0.05, 0.1}.

Usage::

    .venv/bin/python bench/fig_2_12.py [--out DIR] [--sharpness BETA]

writes ``DIR/fig_2_12.png`` (default ``results/figures``) and prints the peak
force of every curve.  ``--sharpness`` overlays the smooth law (dashed).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from singletrack.models.params import coupled_tire_params  # noqa: E402
from singletrack.models.tires import coupled_forces, coupled_parameters  # noqa: E402

LAMBDA_GAMMA_FAMILY = (0.0, 0.05, 0.1, 0.2)
LAMBDA_S_FAMILY = (0.0, 0.02, 0.05, 0.1)


def make_figure(out_dir: Path, sharpness: float | None = None) -> Path:
    """Draw Fig. 2.12 and return the path of the PNG written."""
    p = coupled_tire_params()
    ls = np.linspace(0.0, p.lambda_max, 1001)
    lg = np.linspace(0.0, p.x_max, 1001)
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)

    for g in LAMBDA_GAMMA_FAMILY:
        fx, _ = coupled_forces(ls, g, p)
        (line,) = ax_a.plot(ls, fx, label=rf"$\lambda_\gamma = {g:g}$")
        if sharpness is not None:
            ax_a.plot(ls, coupled_forces(ls, g, p, sharpness)[0], "--", color=line.get_color(), lw=0.9)
        c = coupled_parameters(0.0, g, p)
        print(f"(a) lambda_gamma={g:<5g} k_x={float(c.k_x):8.1f} N  peak F_x={float(c.k_x * c.lambda_sm):7.1f} N"
              f" at lambda_s={float(c.lambda_sm):.3f}")
    for s in LAMBDA_S_FAMILY:
        _, fy = coupled_forces(s, lg, p)
        (line,) = ax_b.plot(lg, fy, label=rf"$\lambda_s = {s:g}$")
        if sharpness is not None:
            ax_b.plot(lg, coupled_forces(s, lg, p, sharpness)[1], "--", color=line.get_color(), lw=0.9)
        c = coupled_parameters(s, 0.0, p)
        print(f"(b) lambda_s={s:<5g}     k_y={float(c.k_y):8.1f} N  peak F_y={float(c.k_y * c.lambda_gm):7.1f} N"
              f" at lambda_gamma={float(c.lambda_gm):.3f}")

    ax_a.set(xlabel=r"slip ratio $\lambda_s$", ylabel=r"$F_x$ (N)",
             title=r"(a) $F_x(\lambda_s)$, $\lambda_\gamma \in \{0, 0.05, 0.1, 0.2\}$")
    ax_b.set(xlabel=r"side-slip ratio $\lambda_\gamma$", ylabel=r"$F_y$ (N)",
             title=r"(b) $F_y(\lambda_\gamma)$, $\lambda_s \in \{0, 0.02, 0.05, 0.1\}$")
    for ax in (ax_a, ax_b):
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_xlim(left=0.0)
        ax.set_ylim(bottom=0.0)
    extra = f"; dashed: smooth law, sharpness {sharpness:g}" if sharpness is not None else ""
    fig.suptitle("Fig. 2.12 (regenerated): coupled piecewise-linear tire forces (2.28), (2.61)-(2.62), "
                 "Sec. 2.6.1 constants; family values chosen by us" + extra, fontsize=9.5)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "fig_2_12.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/figures"), help="output directory")
    parser.add_argument("--sharpness", type=float, default=None, help="overlay the smooth law with this beta")
    args = parser.parse_args(argv)
    print(f"wrote {make_figure(args.out, args.sharpness)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
