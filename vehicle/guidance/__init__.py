"""Decentralized virtual-potential guidance (chapter secs. 2, 3, 5.4).

- :mod:`.params`       GuidanceParams (gains, cell size, safety disc, envelope, sample time)
- :mod:`.potentials`   contour generators p(d) of obstacles, way-points, cell vertices and forces
- :mod:`.lattice`      square formation cell of every peer: vertex attraction, safety-disc repulsion
- :mod:`.rotor`        tangential obstacle term that removes local minima
- :mod:`.field`        total_force: the sum over all known features (eq. 2)
- :mod:`.conditioning` condition: clamp f into the vehicle's envelope (Table 3) and form the command
- :mod:`.ideal_point`  holonomic double-integrator test vehicle (sec. 2.1)
"""
from vehicle.guidance.conditioning import clamp_force, condition, envelope
from vehicle.guidance.field import ForceParts, total_force, total_force_batch
from vehicle.guidance.params import GuidanceParams

__all__ = [
           "ForceParts",
           "GuidanceParams",
           "clamp_force",
           "condition",
           "envelope",
           "total_force",
           "total_force_batch",
]
