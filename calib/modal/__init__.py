"""Experimental modal analysis of FRFs from one or more inputs: LSCF poles, LSFD residues, MAC.

- :mod:`calib.modal.model`: conventions, :class:`ModalModel`;
- :mod:`calib.modal.lscf`: poly-reference LSCF (PolyMAX) poles of one model order;
- :mod:`calib.modal.stabilization`: stabilization diagram, automatic pole selection
  (clusters of stable poles);
- :mod:`calib.modal.lsfd`: residues and residuals for fixed poles;
- :mod:`calib.modal.refine`: pole refinement by output-error least squares;
- :mod:`calib.modal.mac`: modal assurance criterion;
- :mod:`calib.modal.extract`: :func:`extract_modes`, the whole chain in a band.

FRF forms and their conversion are in :mod:`calib.frf.forms`.
"""

from .extract import ModalExtraction, extract_modes
from .lscf import lscf_poles
from .lsfd import lsfd_residues
from .mac import mac
from .model import ModalModel, frequency_damping
from .refine import refine_poles
from .stabilization import (
    PoleClusters,
    StabilizationDiagram,
    cluster_poles,
    select_poles,
    stabilization,
)

__all__ = [
    "ModalExtraction",
    "ModalModel",
    "PoleClusters",
    "StabilizationDiagram",
    "cluster_poles",
    "extract_modes",
    "frequency_damping",
    "lscf_poles",
    "lsfd_residues",
    "mac",
    "refine_poles",
    "select_poles",
    "stabilization",
]
