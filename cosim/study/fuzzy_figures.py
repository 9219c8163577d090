"""Figures of the TS fuzzy controller, after the paper's Figures 4 and 5.

``write_fuzzy_figures`` draws the membership functions of the inputs and the
rule surface f(z1, z2) (3D surface and contour map) with matplotlib's Agg
backend and returns the written PNG paths.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from puma_cosim.components.fuzzy import (RuleBase, TSFuzzySystem, default_rules,  # noqa: E402
                                         memberships)


def _surface(fs: TSFuzzySystem, span: float, n: int):
    z1 = np.linspace(-span * fs.width[0], span * fs.width[0], n)
    z2 = np.linspace(-span * fs.width[1], span * fs.width[1], n)
    Z1, Z2 = np.meshgrid(z1, z2)
    F = np.vectorize(fs.evaluate)(Z1, Z2)
    return Z1, Z2, F


def write_fuzzy_figures(out_dir: str | Path, rules: RuleBase | None = None,
                        width: float = 1.0, dpi: int = 120) -> list[Path]:
    """Write ``fuzzy_membership.png``, ``fuzzy_surface.png`` and
    ``fuzzy_contour.png`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    rules : RuleBase, optional
        Default: the paper's Table 2 (``components/rules/paper_table2.json``).
    width : float
        Universe half-width w of both inputs [-].
    dpi : int

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rules = rules if rules is not None else default_rules()
    fs = TSFuzzySystem(rules, width)
    paths = []

    # Membership functions (Figure 4).
    z = np.linspace(-1.5 * width, 1.5 * width, 601)
    mu = np.array([memberships(x, width) for x in z])
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for k, (name, style) in enumerate(zip(("N", "Z", "P"), ("-", "--", "-."))):
        ax.plot(z, mu[:, k], style, lw=2, label=name)
    ax.axvspan(-1.5 * width, -width, color="0.92")
    ax.axvspan(width, 1.5 * width, color="0.92")
    ax.set_xlabel("z1 = A1 dq  or  z2 = A2 ddq  [-]")
    ax.set_ylabel("membership [-]")
    ax.set_title(f"Input membership functions, universe [-{width:g}, {width:g}]")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(loc="center right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "fuzzy_membership.png")
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)

    # Rule surface (Figure 5).
    Z1, Z2, F = _surface(fs, 1.5, 121)
    fig = plt.figure(figsize=(6.4, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(Z1, Z2, F, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("z1 (error)")
    ax.set_ylabel("z2 (change of error)")
    ax.set_zlabel("f(z1, z2)")
    ax.set_title("TS fuzzy rule surface")
    ax.view_init(elev=28, azim=-130)
    fig.tight_layout()
    paths.append(out / "fuzzy_surface.png")
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.6, 4.8))
    cs = ax.contourf(Z1, Z2, F, levels=np.arange(-12.0, 12.01, 1.0), cmap="RdBu_r")
    ax.contour(Z1, Z2, F, levels=[0.0], colors="k", linewidths=1)
    for c in (-width, -width / 2, width / 2, width):
        ax.axvline(c, color="0.5", lw=0.5, ls=":")
        ax.axhline(c, color="0.5", lw=0.5, ls=":")
    fig.colorbar(cs, ax=ax, label="f [-]  (v = Ku f)")
    ax.set_xlabel("z1 (error)")
    ax.set_ylabel("z2 (change of error)")
    ax.set_title("Rule surface, contours of f")
    fig.tight_layout()
    paths.append(out / "fuzzy_contour.png")
    fig.savefig(paths[-1], dpi=dpi)
    plt.close(fig)
    return paths


if __name__ == "__main__":  # pragma: no cover
    import sys

    for p in write_fuzzy_figures(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"):
        print(p)
