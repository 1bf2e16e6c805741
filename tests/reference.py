"""Independent references for the tests: the same geometry as the controller's float code,
written the plain way with pydrake's types."""

import numpy as np
from pydrake.math import RigidTransform

from drake_gait.hand import FINGERTIP_RADIUS


def contact_in_world(X_WT: RigidTransform, p_TC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contact point p_WC and the unit normal n_W pointing from the fingertip into the
    object, inferred from a tactile reading p_TC and the fingertip's spherical shape."""
    norm = np.linalg.norm(p_TC)
    u_T = p_TC / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    p_WC = X_WT @ (FINGERTIP_RADIUS * u_T)
    return p_WC, X_WT.rotation() @ u_T
