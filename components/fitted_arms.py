"""The closed form fitted for the arm of the paper (Table 1: ``ArmParams()``), stored.

Fitting it (:func:`components.dynamics._identify`: rne at 46 poses) takes 25-35 ms, paid by
every plant instance at start-up; :func:`components.dynamics.model` takes these values for
that arm instead. Keyed by the arm's ``repr`` (exact: floats print round-trip).
tests/components/test_dynamics.py fits them again and holds them equal to the bit (and
prints the new literal if the model changes).
"""

FITS = {   # repr(arm): (d_coef, v_coef) of components.dynamics.ArmModel
    'ArmParams(dh=DHParams(a2=0.4318, a3=0.0203, d3=0.15005, d4=0.4318), '
    'links=(LinkInertia(mass=0.0, com=(0.0, 0.0, 0.0), inertia=(0.0, 0.35, 0.0)), '
    'LinkInertia(mass=17.4, com=(-0.3638, 0.006, 0.2275), inertia=(0.13, 0.524, 0.539)), '
    'LinkInertia(mass=4.8, com=(-0.0203, -0.0141, 0.07), inertia=(0.066, 0.086, 0.0125)),'
    ' LinkInertia(mass=0.82, com=(0.0, 0.019, 0.0), inertia=(0.0018, 0.0013, 0.0018)), '
    'LinkInertia(mass=0.34, com=(0.0, 0.0, 0.0), inertia=(0.0003, 0.0004, 0.0003)), '
    'LinkInertia(mass=0.09, com=(0.0, 0.0, 0.032), inertia=(0.00015, 0.00015, 4e-05))), '
    'gravity=9.81)':
    ((2.5175062713750003, 0.010956925000000207, -0.386119878,
      0.8009306010000004, -0.007099199999999812, -0.16325458675000004,
      -0.011331663, 0.01095692499999988, -0.3861198780000003,
      -0.023750999999999987, -0.6903913435000001, -0.13891381049999996,
      -0.0038075187499999313, -0.13891381049999996, -0.003807518749999997,
      2.1098934005000003, 0.021913850000000012, -0.7722397560000002,
      0.3617793985, 0.010956925000000003, -0.386119878,
      0.3617793984999999),
     (1.6875389974302379e-15, 1.024163999999998, 37.23473790000002,
      8.772200099999997, 0.24892874999999778)),
}
