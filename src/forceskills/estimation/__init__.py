"""Sensorless force estimation (paper section 5.2).

* :mod:`~forceskills.estimation.momentum_observer`: the generalized-momentum
  observer (42)-(43): joint-space external torques r ≈ τ_ext from measured
  motor torques and joint states, on the controller's Pinocchio model.
* :mod:`~forceskills.estimation.wrench`: the task wrench µ = (Jᵀ)† r (44),
  with J the controller's stacked task Jacobian restricted to chosen columns.

See ``docs/estimation.md`` for the discretisation, the gain and the measured
errors.
"""

from forceskills.estimation.momentum_observer import FrictionModel, MomentumObserver
from forceskills.estimation.wrench import WrenchBlock, WrenchEstimator

__all__ = ["FrictionModel", "MomentumObserver", "WrenchBlock", "WrenchEstimator"]
