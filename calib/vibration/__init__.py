"""Vibrational calibration (thesis 3.3.2): parameter FRFs from end-effector FRFs.

- :mod:`calib.vibration.decompose`: :func:`~calib.vibration.decompose.decompose`
  (eq. 3.3 at every spectral line), :class:`~calib.vibration.decompose.Decomposition`;
- :mod:`calib.vibration.postures`: several postures stacked, the expected estimate;
- :mod:`calib.vibration.noise`: standard errors from the measured noise covariance of
  the spectra (the sandwich), their degrees of freedom, the honest rms |z| range;
- :mod:`calib.vibration.jacobian`: the static problem's Jacobian of measured positions;
- :mod:`calib.vibration.loaded`: the Jacobian where the robot sags under its load, and
  the gravity an accelerometer feels tilt (a Jacobian per spectral line);
- :mod:`calib.vibration.static_errors`: the static model's uncertainty in the standard
  errors (errors in variables: declared tolerances, the static posterior, ``dX/dp``);
- :mod:`calib.vibration.solver`: input checks and the column-scaled pseudo-inverse.

The submodules are imported by name (``from calib.vibration.decompose import
decompose``): the function ``decompose`` would shadow its module here.
"""

__all__: list[str] = []
