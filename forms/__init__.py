"""nemablend.forms: the model in pure UFL/numpy (kinematics, directors, energies, analytic references)."""
