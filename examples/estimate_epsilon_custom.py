"""Estimate ε for your own oracle: a user-defined class, registered, measured against the built-in ones.

The oracle here, ``BallisticLinearOracle``, is Ξ_li with one physical fix a user might try: wherever the
contact schedule says the robot is airborne, the CoM follows the ballistic parabola that joins Ξ_li's
take-off and touchdown points in the planned flight time, instead of Ξ_li's straight segments (the
stance phases and the rotation stay Ξ_li's). The script prints its ε̂ next to Ξ_li's and Ξ_prev's.

The same thing from the shell, for any importable class::

    ogmp-epsilon --task dive --oracle examples/estimate_epsilon_custom.py:BallisticLinearOracle li prev

Usage::

    python examples/estimate_epsilon_custom.py [--per-mode 4] [--out runs/epsilon_custom]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import pathlib

import numpy as np

from ogmp.analysis.epsilon import epsilon_filename, estimate_epsilon
from ogmp.analysis.plots import plot_estimates
from ogmp.oracles import Oracle, Reference, make_oracle, register_oracle
from ogmp.oracles.plan import ModePlan
from ogmp.tasks import task_names


class BallisticLinearOracle(Oracle):
    """Ξ_li whose flight phases are ballistic: ``p(t) = p_to + v_to t − g t²/2``, with ``v_to`` chosen so
    that the parabola reaches Ξ_li's touchdown point at the planned touchdown time."""

    name = "li-ballistic"

    def _solve(self, plan: ModePlan) -> Reference:
        n1 = plan.n + 1
        com = plan.com[:n1].copy()
        vel = plan.com_velocity[:n1].copy()
        airborne = ~plan.contact[:n1].any(axis=1)
        g = np.array([0.0, 0.0, -self.srb.gravity])
        k = 0
        while k < n1:
            if airborne[k] and k > 0:
                k0 = k - 1  # the last stance sample: take-off
                k1 = k
                while k1 < n1 and airborne[k1]:
                    k1 += 1
                k_td = min(k1, n1 - 1)  # touchdown sample (or the horizon's end)
                T = (k_td - k0) * plan.dt
                v_to = (com[k_td] - com[k0]) / T - 0.5 * g * T
                t = (np.arange(k0, k_td + 1) - k0)[:, None] * plan.dt
                com[k0 : k_td + 1] = com[k0] + v_to * t + 0.5 * g * t**2
                vel[k0 : k_td + 1] = v_to + g * t
                k = k1
            else:
                k += 1
        return plan.make_reference(
            self.name, com, vel, plan.rotation_vector[:n1].copy(), plan.angular_velocity[:n1].copy()
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=task_names(), default="dive")
    parser.add_argument("--per-mode", type=int, default=4)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/epsilon_custom"))
    args = parser.parse_args()

    register_oracle(BallisticLinearOracle.name, BallisticLinearOracle)  # now make_oracle("li-ballistic") works
    estimates = []
    for name in ("li", BallisticLinearOracle.name, "prev"):
        est = estimate_epsilon(make_oracle(name), args.task, n_per_mode=args.per_mode, progress=True)
        print(est.table())
        est.save(args.out / epsilon_filename(args.task, name))
        estimates.append(est)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"wrote {plot_estimates(estimates, args.out / f'epsilon_{args.task}.png')}")


if __name__ == "__main__":
    main()
