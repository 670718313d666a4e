"""The generic hybrid-system core: the paper's triple (P, S, R) with affine modes.

* :class:`AffineMode` (S): dx/dt = A x + B, flow in closed form by the matrix exponential;
* :class:`Facet` (the faces of P through which trajectories leave a mode's domain) with the
  signed distance u, positive outside;
* :class:`Reset` (R): the jump on a facet, identity on x by default, to a new mode;
* :class:`HybridSystem`: modes, facets and resets given lazily as functions of the mode;
* :class:`HybridTrajectory`: a trajectory on a hybrid time domain (t, j);
* :func:`simulate`: a slow, generic reference event-driven simulator.

The refrigeration system is one instance: :func:`refsync.model.refrigeration.refrigeration_system`.
"""
from .facets import Facet
from .modes import AffineMode
from .resets import Reset, flip
from .simulate import simulate
from .system import HybridSystem, HybridTrajectory

__all__ = ["AffineMode", "Facet", "Reset", "flip", "HybridSystem", "HybridTrajectory", "simulate"]
