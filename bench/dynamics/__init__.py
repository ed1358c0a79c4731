"""The compliant dynamic A4 of the vibration tests: model, equilibrium, linear models, modes.

- :mod:`bench.dynamics.spec`: the compliant, servo-held MjSpec/model
  (:func:`dynamic_spec`, :func:`dynamic_model`), :class:`ServoSettings`, the
  compliance :data:`A4_VIBRATION_COMPLIANCE` (the one A4's
  :data:`bench.robot.compliance.A4_COMPLIANCE`, output of the offline tuner
  ``tools/tune_a4_stiffness.py``) and Table 3.1;
- :mod:`bench.dynamics.equilibrium`: the static equilibrium with the servos
  holding (:func:`hold_equilibrium`);
- :mod:`bench.dynamics.elastic`: the elastic elements (springs, servos,
  tendons: :func:`elastic_elements`);
- :mod:`bench.dynamics.linear`: :func:`linearize` (``mjd_transitionFD``),
  the continuous :func:`mck`, the exact FRF :func:`exact_frf`;
- :mod:`bench.dynamics.modes`: natural frequencies, damping and shapes (:func:`modes`).
"""

from __future__ import annotations

from .elastic import ElasticElement, elastic_elements
from .equilibrium import (
    HINGE_SLIDE,
    Equilibrium,
    hold_equilibrium,
    servo_actuators,
)
from .linear import (
    LinearModel,
    bias_jacobians,
    exact_frf,
    frequency_states,
    linearize,
    mck,
)
from .modes import (
    Modes,
    modes,
)
from .spec import (
    A4_VIBRATION_COMPLIANCE,
    EQUILIBRIUM_KEY,
    QUILL_LATERAL,
    QUILL_LONGITUDINAL,
    TABLE_3_1_HZ,
    TIMESTEP,
    ServoSettings,
    compliant_spec,
    dynamic_model,
    dynamic_spec,
    equilibrium_keyframe,
    modal_posture,
    servo_name,
)

__all__ = [
    "A4_VIBRATION_COMPLIANCE",
    "EQUILIBRIUM_KEY",
    "HINGE_SLIDE",
    "QUILL_LATERAL",
    "QUILL_LONGITUDINAL",
    "TABLE_3_1_HZ",
    "TIMESTEP",
    "ElasticElement",
    "Equilibrium",
    "LinearModel",
    "Modes",
    "ServoSettings",
    "bias_jacobians",
    "compliant_spec",
    "dynamic_model",
    "dynamic_spec",
    "elastic_elements",
    "equilibrium_keyframe",
    "exact_frf",
    "frequency_states",
    "hold_equilibrium",
    "linearize",
    "mck",
    "modal_posture",
    "modes",
    "servo_actuators",
    "servo_name",
]
