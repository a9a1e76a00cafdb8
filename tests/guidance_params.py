"""Explicit guidance parameters for the unit tests of the field and the conditioning.

The unit tests exercise the mechanisms (potentials, lattice, rotor, Table 3) with the gains they
were written for, independently of the scenario-tuned defaults of GuidanceParams (which damp,
park and evaluate the way-point term at the group's centroid; those are tested separately in
tests/test_guidance_tuning.py and end to end in tests/test_scenarios.py).
"""
from vehicle.guidance.params import GuidanceParams

UNIT_TEST_PARAMS = dict(A_plus=7.5, A_peer=7.5, A_p=0.005, A_0=0.1, A_c=0.2, d_c=10.0, A_r=10.0,
                        damping=0.0, u_min=0.3, rdot_max=0.04, turn_speed=0.0, turn_force_min=0.03,
                        waypoint_group_radius=0.0, park_force=0.0)


def unit_test_params(**changes) -> GuidanceParams:
    return GuidanceParams(**{**UNIT_TEST_PARAMS, **changes})
