"""Reach for one box with the whole-body QP IK, with and without learned self-collision
constraints, check both final postures on the exact meshes and save their pictures.

    python examples/pickup_ik.py --box 0.18 -0.18 0.01 --out pickup

The box centre is in the ground frame of the paper's pick-up scenario (metres, x
forward, y left, z up, origin midway between the feet). Prints each method's hand
error d, IK time and colliding links; writes ``<out>/none.png`` and
``<out>/learned.png`` (colliding links in red).
"""

from __future__ import annotations

import argparse
import os

from sca_gym import Boundary, ICub, MeshChecker
from sca_gym.benchmarks.ik import CONTACT
from sca_gym.ik import DifferentialIK, LearnedCollision, NoCollision, pickup
from sca_gym.sim import save_posture_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--box", type=float, nargs=3, default=[0.18, -0.18, 0.01],
                        metavar=("X", "Y", "Z"), help="box centre, m (ground frame)")
    parser.add_argument("--solver", default="daqp", choices=["daqp", "osqp", "proxsuite"])
    parser.add_argument("--out", default="pickup", help="folder for the pictures")
    args = parser.parse_args()

    robot = ICub()
    checker = MeshChecker(robot)
    q0 = pickup.standing_configuration(robot)
    tasks = pickup.pickup_tasks(robot, q0, args.box)
    os.makedirs(args.out, exist_ok=True)
    for name, strategy in (("none", NoCollision()),
                           ("learned", LearnedCollision(Boundary.load(backend="native")))):
        ik = DifferentialIK(robot, strategy, solver=args.solver, damping=pickup.DAMPING)
        ik.solve(q0, tasks)  # first call compiles and warms the caches
        result = ik.solve(q0, tasks)
        links = checker.collided_links(result.joints, CONTACT)
        path = save_posture_png(os.path.join(args.out, f"{name}.png"), result.q, links,
                                robot, f"{name} SCA, box {args.box} m",
                                box=(args.box, pickup.BOX_HALF_EXTENTS))
        print(f"{name:8s} d = {100 * pickup.hand_error(result.errors):5.2f} cm  "
              f"IK {1e3 * result.seconds:6.2f} ms  QP failures {len(result.failures)}  "
              f"collided: {', '.join(links) or 'none'}  -> {path}")


if __name__ == "__main__":
    main()
