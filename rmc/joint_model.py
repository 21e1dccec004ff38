"""Joint models beyond the DH table: transmission-ratio errors and compliance under gravity.

``identify.joint_model`` chooses what the identifier adds to the 36 DH parameters:

============================  ==============================================================
``geometric``                 nothing: the joint angle is the reported ``q``
``compliance``                ``c`` (7, rad/(N m)), named ``1.compliance`` .. ``7.compliance``
``compliance_ratio``          ``rho`` (7, 1) then ``c``: ``1.ratio`` .. ``7.ratio``,
                              ``1.compliance`` .. ``7.compliance``
============================  ==============================================================

**Effective joint angle.** A joint's link angle is the reported angle through a transmission
whose ratio is off by ``rho_k``, less the wind-up of a spring of compliance ``c_k`` that carries
the joint torque ``tau_k`` (poses.csv ``tau1..tau7``: the torque the joint applies to hold the
arm at rest, what the controller reports or its gravity model computes)::

    q_eff,k = q_k + rho_k q_k - c_k tau_k        (each pose, each joint)

and the board pose is the DH chain at ``q_eff``: ``T_w_board(q_eff; zeta)``. The sign makes
``c`` a compliance (>= 0): a link sags the way gravity pulls it, i.e. against the holding
torque; in terms of the torque gravity exerts, ``tau_grav = -tau``, it is
``q + rho q + c tau_grav``. The simulator's truth is the same law at its equilibrium,
``q_link = (1 + rho) q_cmd - C g(q_link)`` (`sim.gravity`), so identified and injected
``rho, c`` agree, up to the controller's torques being those of the nominal model at the
commanded pose rather than the true ones at the link pose (a second-order difference).

**Jacobian columns.** Row k's ``theta`` enters the chain as ``theta_k + q_eff,k``, so a change
of ``q_eff,k`` at pose i moves the board by the same twist as a change of ``theta_k``, but at
that pose alone: with ``A_i`` the board twist per unit ``theta_k`` at pose i (evaluated at
``q_eff``), ``d(board_i)/d rho_k = q_ik A_i`` and ``d(board_i)/d c_k = -tau_ik A_i``. These
per-pose twists are the ``joint`` block's columns of `rmc.kinematics.board_motion`, and every
residual kind maps them to its rows like the DH parameters' (docs/method.md §3, §8). Since a
relative column compares two poses, it is *not* the stacked ``theta_k`` column scaled by one
number: the scaling happens per pose before the pairing.
"""

from __future__ import annotations

import numpy as np

from .dh import N_JOINTS, PARAMETER_NAMES

JOINT_MODELS: tuple[str, ...] = ("geometric", "compliance", "compliance_ratio")
RATIO_NAMES: tuple[str, ...] = tuple(f"{k}.ratio" for k in range(1, N_JOINTS + 1))
COMPLIANCE_NAMES: tuple[str, ...] = tuple(f"{k}.compliance" for k in range(1, N_JOINTS + 1))
#: Units of the joint-model parameters, by kind (for reports).
UNITS = {"ratio": "1", "compliance": "rad/(N m)"}
#: Columns of rows 1..7's theta in the 36-parameter vector.
JOINT_THETA_COLUMNS = np.array([PARAMETER_NAMES.index(f"{k}.theta")
                                for k in range(1, N_JOINTS + 1)])


def _check_model(joint_model: str) -> None:
    if joint_model not in JOINT_MODELS:
        raise ValueError(f"joint_model must be one of {', '.join(JOINT_MODELS)}, "
                         f"got {joint_model!r}")


def parameter_names(joint_model: str) -> tuple[str, ...]:
    """The joint model's parameter names, in the order of its vector.

    ``()`` for ``geometric``; ``1.compliance..7.compliance`` for ``compliance``;
    ``1.ratio..7.ratio, 1.compliance..7.compliance`` for ``compliance_ratio``.
    """
    _check_model(joint_model)
    return {"geometric": (), "compliance": COMPLIANCE_NAMES,
            "compliance_ratio": RATIO_NAMES + COMPLIANCE_NAMES}[joint_model]


def needs_torques(joint_model: str) -> bool:
    """True when the model has compliances, which need poses.csv's ``tau1..tau7``."""
    _check_model(joint_model)
    return joint_model != "geometric"


def parameter_vector(joint_model: str, ratio: np.ndarray, compliance: np.ndarray) -> np.ndarray:
    """The model's flat vector from ``rho`` (7,) and ``c`` (7,), shape (0,), (7,) or (14,)."""
    _check_model(joint_model)
    ratio = np.asarray(ratio, dtype=float).reshape(N_JOINTS)
    compliance = np.asarray(compliance, dtype=float).reshape(N_JOINTS)
    return {"geometric": np.zeros(0), "compliance": compliance,
            "compliance_ratio": np.concatenate([ratio, compliance])}[joint_model].copy()


def ratio_and_compliance(joint_model: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rho`` (7,) and ``c`` (7,) of a flat vector (zeros where the model has none)."""
    names = parameter_names(joint_model)
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (len(names),):
        raise ValueError(f"joint model {joint_model} has {len(names)} parameters, got "
                         f"{x.size}")
    ratio, compliance = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
    if joint_model == "compliance":
        compliance = x.copy()
    elif joint_model == "compliance_ratio":
        ratio, compliance = x[:N_JOINTS].copy(), x[N_JOINTS:].copy()
    return ratio, compliance


def effective_angles(q_rad: np.ndarray, tau_Nm: np.ndarray | None, ratio: np.ndarray,
                     compliance: np.ndarray) -> np.ndarray:
    """``q_eff = q + rho q - c tau``.

    Parameters
    ----------
    q_rad : array, shape (n, 7)
        Reported joint angles.
    tau_Nm : array, shape (n, 7), or None
        Joint torques at rest (holding the arm); None only with zero ``compliance``.
    ratio : array, shape (7,)
        ``rho``, relative transmission-ratio errors (1).
    compliance : array, shape (7,)
        ``c``, rad/(N m).

    Returns
    -------
    q_eff_rad : array, shape (n, 7)
        Equal to ``q_rad`` (bit for bit) when ``rho`` and ``c`` are zero.
    """
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    ratio = np.asarray(ratio, dtype=float).reshape(N_JOINTS)
    compliance = np.asarray(compliance, dtype=float).reshape(N_JOINTS)
    q_eff = q + ratio * q
    if np.any(compliance != 0):
        if tau_Nm is None:
            raise ValueError("a compliance needs the joint torques (poses.csv tau1..tau7)")
        q_eff = q_eff - compliance * np.asarray(tau_Nm, dtype=float).reshape(q.shape)
    return q_eff
