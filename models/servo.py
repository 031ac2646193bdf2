"""The servo models of Appendix D: decoupled joint kinematics of 1st, 2nd and 4th order.

Each returns a :class:`models.lti.TransferFunction` from the position reference u (rad or m)
to the joint position; ``.to_state_space()`` gives the state-space form and
:func:`models.lti.simulate_zoh` its exact response to a sampled reference.
"""

from __future__ import annotations

import numpy as np

from models.lti import TransferFunction
from models.validate import positive


def first_order(K_p: float) -> TransferFunction:
    """G(s) = K_p / (s + K_p)  # eq. D.1.  K_p: position loop gain, 1/s."""
    K_p = positive("K_p", K_p, "1/s")
    return TransferFunction(np.array([K_p]), np.array([1.0, K_p]))


def second_order(K_p: float, K_v: float) -> TransferFunction:
    """G(s) = K_p K_v / (s² + K_v s + K_p K_v)  # eq. D.2 (eq. 3.9 for the arms).

    K_p: position loop gain, 1/s. K_v: velocity loop gain, 1/s.
    """
    K_p = positive("K_p", K_p, "1/s")
    K_v = positive("K_v", K_v, "1/s")
    return TransferFunction(np.array([K_p * K_v]), np.array([1.0, K_v, K_p * K_v]))


def fourth_order(K_p: float, K_vg: float, K_L: float, D_L: float, J_M: float,
                 J_L: float) -> TransferFunction:
    """G(s) = a0 / (a4 s⁴ + a3 s³ + a2 s² + a1 s + a0)  # eq. D.3, coefficients of eq. 2.12.

    Appendix D's D.3 drops the K_L·D_L term of a1 (a misprint, docs/readings.md §1.1); this uses the
    coefficients of eq. 2.12, which follow from eqs. 2.9–2.10. Units: K_p 1/s,
    K_vg N·m·s/rad, K_L N·m/rad, D_L N·m·s/rad, J_M and J_L kg·m².
    """
    from models.belt import BeltDriveParams, load_transfer_function

    return load_transfer_function(BeltDriveParams(K_p=K_p, K_vg=K_vg, K_L=K_L, D_L=D_L,
                                                  J_M=J_M, J_L=J_L))
