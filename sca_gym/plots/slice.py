"""The paper's Fig. 2 for our robot: Gamma of one submodel over two of its joints.

Every other joint stays at a named posture. The figure shows Gamma (colour), its zero
level set (the learned boundary, black), the region Gamma < 0 (hatched), the gradient
of Gamma projected on the two joints (arrows, pointing away from collision), and the
true boundary, distance = margin, from the exact MeshChecker (red, dashed).
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from ..boundary import Boundary
from ..mesh_checker import MeshChecker
from ..postures import posture
from ..robot import ICub
from ..submodels import submodel


def plot_slice(robot: ICub, number: int, joints: tuple[str, str], out: str,
               base: str = "home", resolution: int = 80, mesh_resolution: int = 40,
               models: str = "icub_v2_5", margin: str = "1cm") -> dict:
    """Draw the slice to ``out`` (PNG); returns a summary (agreement of the learned
    and true labels on the mesh grid)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sm = submodel(number)
    unknown = [j for j in joints if j not in sm.joints]
    if len(joints) != 2 or joints[0] == joints[1] or unknown:
        raise ValueError(f"choose two different joints of submodel {number}: "
                         f"{', '.join(sm.joints)}" + (f" (not in it: {unknown})" if unknown
                                                       else ""))
    boundary = Boundary.load(models, margin, robot)
    ia, ib = (robot.index(j) for j in joints)
    q0 = posture(base, robot)

    def grid(n: int):
        a = np.linspace(robot.lower[ia], robot.upper[ia], n)
        b = np.linspace(robot.lower[ib], robot.upper[ib], n)
        aa, bb = np.meshgrid(a, b)
        q = np.tile(q0, (aa.size, 1))
        q[:, ia], q[:, ib] = aa.ravel(), bb.ravel()
        return aa, bb, q

    aa, bb, q = grid(resolution)
    g, dg = boundary.gamma_and_grad(q)
    k = number - 1
    gamma = g[:, k].reshape(aa.shape)
    ma, mb, mq = grid(mesh_resolution)
    checker = MeshChecker(robot)
    dist = np.array([checker.distances(x, [number])[0]
                     for x in tqdm(mq, desc="mesh distances", unit="posture", leave=False)])
    learned_free = boundary.gamma(mq)[:, k] > 0
    agree = float(np.mean(learned_free == (dist >= boundary.margin)))

    fig, ax = plt.subplots(figsize=(7, 6))
    lim = np.abs(gamma).max()
    im = ax.pcolormesh(np.rad2deg(aa), np.rad2deg(bb), gamma, cmap="RdBu", vmin=-lim,
                       vmax=lim, shading="auto")
    fig.colorbar(im, ax=ax, label=f"Gamma_{number} (> 0 free)")
    learned_boundary = bool(gamma.min() < 0 < gamma.max())
    if learned_boundary:  # contour levels need both sides of Gamma = 0 on the slice
        ax.contourf(np.rad2deg(aa), np.rad2deg(bb), gamma, levels=[gamma.min() - 1, 0],
                    colors="none", hatches=["//"])
        ax.contour(np.rad2deg(aa), np.rad2deg(bb), gamma, levels=[0], colors="k",
                   linewidths=2)
    if dist.min() < boundary.margin <= dist.max():
        ax.contour(np.rad2deg(ma), np.rad2deg(mb), dist.reshape(ma.shape),
                   levels=[boundary.margin], colors="red", linestyles="--", linewidths=2)
    step = max(1, resolution // 16)
    arrows = dg[:, k][:, [ia, ib]].reshape(*aa.shape, 2)
    norm = np.linalg.norm(arrows, axis=-1, keepdims=True) + 1e-12
    arrows = arrows / norm
    ax.quiver(np.rad2deg(aa[::step, ::step]), np.rad2deg(bb[::step, ::step]),
              arrows[::step, ::step, 0], arrows[::step, ::step, 1], color="0.2", width=0.003)
    ax.set_xlabel(f"{joints[0]} [deg]")
    ax.set_ylabel(f"{joints[1]} [deg]")
    mesh_boundary = bool(dist.min() < boundary.margin <= dist.max())
    none = [name for name, there in (("learned", learned_boundary),
                                     ("mesh", mesh_boundary)) if not there]
    note = (f"; this slice holds no {' and no '.join(none)} boundary (all "
            f"{'free' if gamma.min() > 0 else 'collided'} for Gamma)" if none else "")
    ax.set_title(f"Submodel {number}: learned boundary (black) vs mesh distance = "
                 f"{boundary.margin * 100:g} cm (red)\nother joints at '{base}'; labels agree "
                 f"on {100 * agree:.1f} % of a {mesh_resolution}x{mesh_resolution} grid"
                 f"{note}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return {"submodel": number, "joints": list(joints), "base_posture": base,
            "label_agreement": agree, "out": out, "learned_boundary": learned_boundary,
            "mesh_boundary": mesh_boundary}
