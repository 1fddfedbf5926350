"""Single-rigid-body (SRB) dynamics of a legged robot (paper Eqs. 6-8).

Continuous model, world frame, about the centre of mass (CoM)::

    m (p̈ + g e_z) = Σ_i f_i
    d/dt (I_w ω)  = Σ_i (r_i × f_i + τ_i) = Σ_i τ̄_i,      I_w = R I_b Rᵀ

with ``r_i`` the foot position relative to the CoM, ``f_i`` the foot force, ``τ_i`` the moment a
(line) foot exerts and ``τ̄_i`` the paper's auxiliary moment. Freezing the orientation at a horizon's
average ``R̄`` and taking ``τ̄`` as the input makes the model linear time-invariant.

Linear state (12) and input (6 per foot)
----------------------------------------
``x = [θ (3), p (3), ω (3), v (3)]``: the rotation vector accumulated by ω (rad), the CoM position (m),
the angular velocity (rad/s) and the CoM velocity (m/s). ``u_i = [f_i (3) N, τ̄_i (3) N·m]``.
Rotational quantities are expressed in the axes of the frame whose inertia is passed
(``I_b`` gives the body-aligned frame of ``R̄``: then the model does not depend on ``R̄`` at all);
translational quantities in world axes. Gravity is an affine term, not a 13th state: the
gravity-augmented 13-state model has an uncontrollable unit eigenvalue that makes the DARE ill-posed
(see :meth:`SRBModel.continuous_augmented`). Gravity compensation ``ū`` cancels the affine term of the
exact zero-order-hold model exactly (:meth:`SRBModel.gravity_compensation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ogmp.rotations import cross, quat_multiply, quat_normalize, quat_to_matrix

Array = NDArray[np.float64]

STATE_DIM = 12
WRENCH_DIM = 6
GRAVITY = 9.81

__all__ = ["GRAVITY", "STATE_DIM", "WRENCH_DIM", "DiscreteSRB", "SRBModel", "SRBTrajectory"]


@dataclass(frozen=True)
class DiscreteSRB:
    """Exact zero-order-hold discretisation ``x⁺ = A x + B u + d`` over ``dt`` seconds.

    Shapes: ``A (12, 12)``, ``B (12, 6 n_feet)``, ``d (12,)`` (the gravity drift).
    """

    A: Array
    B: Array
    d: Array
    dt: float


@dataclass(frozen=True)
class SRBTrajectory:
    """A trajectory of the nonlinear SRB, ``n + 1`` samples at ``dt``.

    ``position (n+1, 3)`` CoM [m, world], ``quaternion (n+1, 4)`` (w, x, y, z), ``linear_velocity`` and
    ``angular_velocity`` ``(n+1, 3)`` [world].
    """

    position: Array
    quaternion: Array
    linear_velocity: Array
    angular_velocity: Array


@dataclass(frozen=True)
class SRBModel:
    """Mass and body-frame inertia of a single rigid body, plus gravity.

    Parameters
    ----------
    mass : float
        Total mass [kg], > 0.
    inertia_body : (3, 3) array
        Inertia about the CoM in body axes [kg·m²], symmetric positive definite.
    gravity : float
        Gravitational acceleration [m/s²] along -z (world).
    """

    mass: float
    inertia_body: Array
    gravity: float = GRAVITY
    _inertia_inv: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"mass: must be a finite positive number, got {self.mass!r}")
        inertia = np.asarray(self.inertia_body, dtype=float)
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia_body: expected shape (3, 3), got {inertia.shape}")
        if not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T, atol=1e-12):
            raise ValueError(f"inertia_body: must be finite and symmetric, got {inertia.tolist()}")
        if np.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError(f"inertia_body: must be positive definite, got {inertia.tolist()}")
        object.__setattr__(self, "inertia_body", inertia)
        object.__setattr__(self, "_inertia_inv", np.linalg.inv(inertia))

    @classmethod
    def from_robot(cls, robot: object, gravity: float = GRAVITY) -> SRBModel:
        """SRB of a :class:`ogmp.models.RobotModel` (its mass and composite inertia about the CoM)."""
        return cls(mass=float(robot.mass), inertia_body=np.asarray(robot.inertia_com), gravity=gravity)

    # ------------------------------------------------------------------ linear model
    def continuous(self, n_feet: int = 1, inertia: ArrayLike | None = None) -> tuple[Array, Array, Array]:
        """Continuous LTI model ``ẋ = A x + B u + c``.

        Parameters
        ----------
        n_feet : int
            Number of wrench inputs (``n_feet = 1`` models the total wrench).
        inertia : (3, 3) array, optional
            Inertia in the axes of the rotational coordinates; default the body inertia
            (rotational coordinates in the body-aligned frame of the frozen orientation).

        Returns
        -------
        A (12, 12), B (12, 6 n_feet), c (12,)
        """
        if n_feet < 1:
            raise ValueError(f"n_feet: must be >= 1, got {n_feet}")
        inv = self._inertia_inv if inertia is None else np.linalg.inv(np.asarray(inertia, dtype=float))
        A = np.zeros((STATE_DIM, STATE_DIM))
        A[0:3, 6:9] = np.eye(3)
        A[3:6, 9:12] = np.eye(3)
        B = np.zeros((STATE_DIM, WRENCH_DIM * n_feet))
        for i in range(n_feet):
            B[9:12, 3 * i : 3 * i + 3] = np.eye(3) / self.mass
            B[6:9, 3 * n_feet + 3 * i : 3 * n_feet + 3 * i + 3] = inv
        c = np.zeros(STATE_DIM)
        c[11] = -self.gravity
        return A, B, c

    def continuous_augmented(self, n_feet: int = 1) -> tuple[Array, Array]:
        """The paper's 13-state form with gravity as a constant state ``g`` (Eq. 8).

        Returns ``A (13, 13), B (13, 6 n_feet)``. Its unit eigenvalue of ``g`` is uncontrollable, so the
        DARE on it is ill-posed; it is given for reference and tests.
        """
        A, B, c = self.continuous(n_feet)
        A13 = np.zeros((13, 13))
        A13[:12, :12] = A
        A13[:12, 12] = c / self.gravity
        B13 = np.vstack([B, np.zeros((1, B.shape[1]))])
        return A13, B13

    def discretize(self, dt: float, n_feet: int = 1, inertia: ArrayLike | None = None) -> DiscreteSRB:
        """Exact zero-order-hold discretisation over ``dt`` [s] (matrix exponential of the block system)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite positive number of seconds, got {dt!r}")
        A, B, c = self.continuous(n_feet, inertia)
        n, m = B.shape
        M = np.zeros((n + m + 1, n + m + 1))
        M[:n, :n] = A
        M[:n, n : n + m] = B
        M[:n, n + m] = c
        E = expm(M * dt)
        return DiscreteSRB(
            A=np.ascontiguousarray(E[:n, :n]),
            B=np.ascontiguousarray(E[:n, n : n + m]),
            d=E[:n, n + m].copy(),
            dt=float(dt),
        )

    def gravity_compensation(self, n_feet: int = 1) -> Array:
        """Input ``ū (6 n_feet,)`` with ``B ū = -c``: the weight shared equally by ``n_feet`` feet.

        With exact ZOH this also gives ``B_d ū = -d`` exactly.
        """
        u = np.zeros(WRENCH_DIM * n_feet)
        u[2 : 3 * n_feet : 3] = self.mass * self.gravity / n_feet
        return u

    # -------------------------------------------------------------- nonlinear model
    def simulate(
        self,
        position: ArrayLike,
        quaternion: ArrayLike,
        linear_velocity: ArrayLike,
        angular_velocity: ArrayLike,
        forces: ArrayLike,
        moments: ArrayLike,
        foot_positions: ArrayLike,
        dt: float,
        substeps: int = 10,
    ) -> SRBTrajectory:
        """Integrate the nonlinear SRB (gyroscopic terms and rotating inertia included) with RK4.

        Wrenches are held over each interval ``[t_k, t_k + dt)`` (zero-order hold); the moment arm
        ``r_i = foot_position_i - p`` follows the integrated CoM.

        Parameters
        ----------
        position, linear_velocity, angular_velocity : (3,)
            Initial CoM position [m], velocity [m/s] and angular velocity [rad/s], world frame.
        quaternion : (4,)
            Initial orientation (w, x, y, z).
        forces, moments : (n, n_feet, 3)
            Foot forces [N] and foot moments τ_i [N·m], world frame, per interval.
        foot_positions : (n, n_feet, 3)
            Foot contact points [m, world] per interval.
        dt : float
            Interval length [s].
        substeps : int
            RK4 steps per interval.
        """
        forces = np.asarray(forces, dtype=float)
        moments = np.asarray(moments, dtype=float)
        feet = np.asarray(foot_positions, dtype=float)
        if forces.ndim != 3 or forces.shape[-1] != 3:
            raise ValueError(f"forces: expected shape (n, n_feet, 3), got {forces.shape}")
        if moments.shape != forces.shape or feet.shape != forces.shape:
            raise ValueError(
                f"moments/foot_positions: shapes {moments.shape}/{feet.shape} must equal forces {forces.shape}"
            )
        n = forces.shape[0]
        p = np.asarray(position, dtype=float).copy()
        q = quat_normalize(quaternion)
        v = np.asarray(linear_velocity, dtype=float).copy()
        R0 = quat_to_matrix(q)
        L = R0 @ self.inertia_body @ R0.T @ np.asarray(angular_velocity, dtype=float)
        out_p, out_q, out_v, out_w = [p.copy()], [q.copy()], [v.copy()], [self._omega(q, L)]
        h = dt / substeps
        g = np.array([0.0, 0.0, -self.gravity])

        for k in range(n):
            f_tot = forces[k].sum(axis=0)
            tau_feet = moments[k].sum(axis=0)
            fk, rk = forces[k], feet[k]

            def deriv(p_, q_, v_, L_, fk=fk, rk=rk, f_tot=f_tot, tau_feet=tau_feet):
                w_ = self._omega(q_, L_)
                torque = cross(rk - p_, fk).sum(axis=0) + tau_feet
                qdot = 0.5 * quat_multiply(np.concatenate([[0.0], w_]), q_)
                return v_, qdot, f_tot / self.mass + g, torque

            for _ in range(substeps):
                k1 = deriv(p, q, v, L)
                k2 = deriv(p + h / 2 * k1[0], q + h / 2 * k1[1], v + h / 2 * k1[2], L + h / 2 * k1[3])
                k3 = deriv(p + h / 2 * k2[0], q + h / 2 * k2[1], v + h / 2 * k2[2], L + h / 2 * k2[3])
                k4 = deriv(p + h * k3[0], q + h * k3[1], v + h * k3[2], L + h * k3[3])
                p = p + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                q = quat_normalize(q + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))
                v = v + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
                L = L + h / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
            out_p.append(p.copy())
            out_q.append(q.copy())
            out_v.append(v.copy())
            out_w.append(self._omega(q, L))
        return SRBTrajectory(np.array(out_p), np.array(out_q), np.array(out_v), np.array(out_w))

    def _omega(self, q: Array, L: Array) -> Array:
        R = quat_to_matrix(q)
        return R @ (self._inertia_inv @ (R.T @ L))
