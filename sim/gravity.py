"""Gravity torques of a MuJoCo arm and the static equilibrium of compliant joints.

A cable-driven joint k is a motor-side angle ``theta_k`` (what the motor and its encoder
reach, through a transmission whose true ratio is off by the relative error ``rho_k``) and a
spring of compliance ``c_k`` (rad/(N m)) to the link. At rest the spring carries the torque
that holds the link against gravity::

    theta       = (1 + rho) * q_cmd                        (elementwise)
    g(q)        = qfrc_bias(q, qdot = 0)                   (N m; MuJoCo's own dynamics)
    q_link      = theta - C g(q_link),  C = diag(c)

``g`` is the gravity term of ``M(q) q'' + C(q, q') q' + g(q) = tau``: the torque the joint must
*apply* to hold the arm still, equal and opposite to the torque gravity exerts on it
(``g = dU/dq`` with U the potential energy; `tests/sim/test_sim_gravity.py` checks this against
finite differences of MuJoCo's ``mj_energyPos``). So a link sags the way gravity pulls it:
with ``g_k > 0`` the spring is wound by ``c_k g_k`` and the link lags behind ``theta_k``.
The same ``g`` is what a controller's gravity model computes and what poses.csv's ``tau1..tau7``
hold.

The fixed point ``q <- theta - C g(q)`` contracts with the factor ``|C dg/dq|`` (about 1e-2
for the WAM at its joints' real compliance), so a few iterations reach 1e-12 rad; all poses
iterate together, MuJoCo evaluating ``g`` pose by pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmc.dh import N_JOINTS

from . import _mujoco as mj


@dataclass(frozen=True)
class JointEquilibrium:
    """Link angles at rest and the torques that hold them.

    Attributes
    ----------
    q_link_rad : array, shape (n, 7)
        Link-side joint angles at the static equilibrium.
    tau_Nm : array, shape (n, 7)
        ``g(q_link)``: the joint torques holding the arm against gravity, N m.
    iterations : int
        Fixed-point iterations taken.
    residual_rad : float
        ``max |q_link - theta + C g(q_link)|`` over poses and joints, rad.
    """

    q_link_rad: np.ndarray
    tau_Nm: np.ndarray
    iterations: int
    residual_rad: float


class GravityModel:
    """``g(q)`` of a compiled model whose hinges are named ``j1``..``j7``.

    Parameters
    ----------
    model : mujoco.MjModel
        E.g. `sim.scene.Scene.model` of the true or the nominal table.
    """

    def __init__(self, model):
        self.model = model
        self.data = mj.mujoco.MjData(model)
        joints = [mj.object_id(model, "joint", f"j{k}") for k in range(1, N_JOINTS + 1)]
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in joints])
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in joints])

    def torques(self, q_rad: np.ndarray) -> np.ndarray:
        """``g(q)``: joint torques that hold the arm at rest, N m.

        Parameters
        ----------
        q_rad : array, shape (n, 7)

        Returns
        -------
        tau_Nm : array, shape (n, 7)
        """
        q = np.atleast_2d(np.asarray(q_rad, dtype=float))
        tau = np.empty_like(q)
        d = self.data
        d.qvel[:] = 0.0
        for i, qi in enumerate(q):  # MuJoCo's dynamics are per pose
            d.qpos[self.qpos_adr] = qi
            # position stage + velocity stage give qfrc_bias (RNE at zero acceleration)
            mj.mujoco.mj_fwdPosition(self.model, d)
            mj.mujoco.mj_fwdVelocity(self.model, d)
            tau[i] = d.qfrc_bias[self.dof_adr]
        return tau


def joint_equilibrium(gravity: GravityModel, q_cmd_rad: np.ndarray,
                      compliance_rad_per_Nm: np.ndarray, transmission_ratio: np.ndarray,
                      tol_rad: float = 1e-12, max_iterations: int = 100) -> JointEquilibrium:
    """Solve ``q_link = (1 + rho) * q_cmd - C g(q_link)`` by fixed-point iteration.

    Parameters
    ----------
    gravity : GravityModel
        Of the true robot.
    q_cmd_rad : array, shape (n, 7)
        Motor-side commanded angles (repeatability noise included), rad.
    compliance_rad_per_Nm : array, shape (7,)
        ``c``, >= 0.
    transmission_ratio : array, shape (7,)
        ``rho``, relative errors (1).
    tol_rad : float
        Stop when no angle moved more than this in the last iteration.
    max_iterations : int

    Returns
    -------
    equilibrium : JointEquilibrium
        With zero ``c`` and ``rho``, ``q_link`` is ``q_cmd`` exactly.

    Raises
    ------
    RuntimeError
        When the iteration does not settle (a compliance so large that the arm would fold).
    """
    q_cmd = np.atleast_2d(np.asarray(q_cmd_rad, dtype=float))
    c = np.asarray(compliance_rad_per_Nm, dtype=float).reshape(N_JOINTS)
    rho = np.asarray(transmission_ratio, dtype=float).reshape(N_JOINTS)
    theta = q_cmd + rho * q_cmd
    q = theta.copy()
    tau = gravity.torques(q)
    iterations = 0
    if np.any(c != 0):
        step = np.inf
        while step > tol_rad:
            if iterations == max_iterations:
                raise RuntimeError(f"joint equilibrium: no convergence in {max_iterations} "
                                   f"iterations (last step {step:.3g} rad); the compliance "
                                   f"{c.max():.3g} rad/(N m) is too large")
            q_next = theta - c * tau
            step = float(np.max(np.abs(q_next - q)))
            q = q_next
            tau = gravity.torques(q)
            iterations += 1
    residual = float(np.max(np.abs(q - theta + c * tau))) if q.size else 0.0
    return JointEquilibrium(q, tau, iterations, residual)


def joint_torques_at_rest(true_scene, nominal_scene, truth, q_cmd_rad: np.ndarray,
                          q_motor_rad: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the true links come to rest, and the torques the truth and the controller see.

    Parameters
    ----------
    true_scene, nominal_scene : sim.scene.Scene
        Compiled from the true and from the nominal table.
    truth : sim.truth.TrueRobot
        Its ``joint_compliance_rad_per_Nm`` and ``transmission_ratio``.
    q_cmd_rad : array, shape (n, 7)
        Commanded angles (what the controller reports).
    q_motor_rad : array, shape (n, 7)
        Where the motors really went (commanded + repeatability noise).

    Returns
    -------
    q_link_rad : array, shape (n, 7)
        `joint_equilibrium` of the true robot (``q_motor_rad`` itself without joint errors).
    tau_true_Nm : array, shape (n, 7)
        ``g(q_link)`` of the true robot.
    tau_nominal_Nm : array, shape (n, 7)
        ``g(q_cmd)`` of the nominal robot: the controller's gravity model.
    """
    eq = joint_equilibrium(GravityModel(true_scene.model), q_motor_rad,
                           truth.joint_compliance_rad_per_Nm, truth.transmission_ratio)
    return eq.q_link_rad, eq.tau_Nm, GravityModel(nominal_scene.model).torques(q_cmd_rad)
