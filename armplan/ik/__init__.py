"""Inverse kinematics (api: solve_ik, solve_ik_batch; request: results and input checks;
dispatch, armsolve, freejoint, newton, single: the closed-form solve per chain kind and the
search over the 7-DOF free joint; analytic, armpoint, kernel, search, pose7, scalar: the closed
forms; numeric: the CasADi fallback; residuals: FK errors of an answer).

Inverse kinematics: closed form first (corrected eq 2 and 11-15 of the paper, the arm's
hand point with its swivel, the 7-DOF chains with one free joint), a numerical fallback
(CasADi: a projected Levenberg-Marquardt as one expanded SX function, then IPOPT) second.

Public API::

    solve_ik(chain, position, rotation=None, seed=None, *, all_solutions=False,
             priority="position", pos_tol=1e-6, rot_tol=1e-6, numeric_fallback=True,
             weights=None) -> IKResult
    solve_ik_batch(chain, positions, rotations=None, seeds=None, **kw) -> IKBatchResult

Parametrized closed forms for the path stage::

    arm_wrist_ik(chain, position, swivel, seed=None, waist_q=None)  # arm, given elbow swivel
    chain_pose_ik(chain, T, free_value, seed=None)                  # 7-DOF, given waist_w2
    arm_frame5_ik(R5, e, b_sh, b_el, seed_theta)                    # Table II, one branch
    waist_ik(chain, T=None, position=None, seed=None)               # Table I, eq 2
"""

from armplan.ik.analytic import arm_frame5_ik, supports, waist_ik
from armplan.ik.api import solve_ik, solve_ik_batch
from armplan.ik.armpoint import arm_wrist_ik, swivel_circle
from armplan.ik.numeric import solve_numeric
from armplan.ik.pose7 import chain_pose_ik
from armplan.ik.request import IKBatchResult, IKResult

__all__ = ["IKBatchResult", "IKResult", "arm_frame5_ik", "arm_wrist_ik", "chain_pose_ik",
           "solve_ik", "solve_ik_batch", "solve_numeric", "supports", "swivel_circle",
           "waist_ik"]
