# Oblique impact of two soft, spinning cohesive spheres (r = 1 mm, E 1e6 Pa) at e = 0.2,
# the study's restitution, pressed to delta/R* ~ 0.2 (R* = r/2: delta ~ 0.1 mm, 10 %
# of r), where the stiffness k ~ sqrt(delta) changes most within one contact. The centres
# approach along x at 2 x 0.42 m/s with a relative tangential velocity (+-0.15 m/s along
# y) and spins about z: the contact sticks and slides while the overlap grows and shrinks,
# so that the shear history rule (stored displacement x current stiffness in LIGGGHTS,
# a sum of increments at each step's stiffness in YADE's own Mindlin) matters
# (tests/test_contact_agreement.py runs it for every law). Units: SI.
law: sjkr
friction_cap: null            # null: the law's default (sjkr -> hertz_minus_cohesion)
dt: 5.0e-7                    # ~0.2 % of the Rayleigh time (2.7e-4 s)
duration: 1.0e-3              # 2000 steps: approach 2 us, contact ~0.6-0.8 ms, after
output_interval: 1.0e-6
restitution: 0.2
friction: 0.3
cohesion_energy_density: 5.0e+3   # cohesion ~10-20 % of the peak force at delta ~ 0.1 mm
gravity: [0.0, 0.0, 0.0]
materials:
  soft: {young: 1.0e+6, poisson: 0.25, density: 2500.0}
bodies:
  - shape: sphere
    radius: 0.001
    material: soft
    position: [-0.001001, 0.0, 0.0]
    velocity: [0.42, 0.075, 0.0]
    angular_velocity: [0.0, 0.0, 300.0]
  - shape: sphere
    radius: 0.001
    material: soft
    position: [0.001001, 0.0, 0.0]
    velocity: [-0.42, -0.075, 0.0]
    angular_velocity: [0.0, 0.0, -100.0]
