# Oblique impact of two spinning glass spheres (r = 10 mm) with sjkr cohesion.
# The centres approach along x at 2 x 3 m/s with a relative tangential velocity
# (+-2 m/s along y) and opposite spins about z: the contact slides, then the
# tangential history sticks. Units: SI (m, s, kg, Pa, J/m^3).
law: sjkr
friction_cap: null            # null: the law's default (sjkr -> hertz_minus_cohesion)
dt: 1.0e-7                    # ~0.8 % of the Rayleigh time (1.24e-5 s)
duration: 1.0e-4              # 1000 steps
output_interval: 2.0e-7       # every other step: 501 rows
restitution: 0.8
friction: 0.3
cohesion_energy_density: 3.0e+6
gravity: [0.0, 0.0, 0.0]
materials:
  glass: {young: 4.8e+10, poisson: 0.25, density: 2500.0}
bodies:
  - shape: sphere
    radius: 0.01
    material: glass
    position: [-0.01006, 0.0, 0.0]
    velocity: [3.0, 2.0, 0.0]
    angular_velocity: [0.0, 0.0, 150.0]
  - shape: sphere
    radius: 0.01
    material: glass
    position: [0.01006, 0.0, 0.0]
    velocity: [-3.0, -2.0, 0.0]
    angular_velocity: [0.0, 0.0, -50.0]
