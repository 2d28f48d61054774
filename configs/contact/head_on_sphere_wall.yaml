# A glass sphere (r = 10 mm) falling at 2 m/s onto a steel wall, under gravity.
# Cohesion is not applied to sphere-wall contacts (the default of both backends),
# so this is a plain Hertz impact with damping. Units: SI.
law: sjkr2
friction_cap: null
dt: 1.0e-7
duration: 1.5e-4              # 1500 steps: approach 25 us, contact ~70 us
output_interval: 2.0e-7
restitution: 0.7
friction: 0.5
cohesion_energy_density: 3.0e+6
gravity: [0.0, 0.0, -9.81]
materials:
  glass: {young: 4.8e+10, poisson: 0.25, density: 2500.0}
  steel: {young: 2.0e+11, poisson: 0.3, density: 7800.0}
bodies:
  - shape: sphere
    radius: 0.01
    material: glass
    position: [0.0, 0.0, 0.01005]
    velocity: [0.0, 0.0, -2.0]
  - shape: wall
    material: steel
    point: [0.0, 0.0, 0.0]
    normal: [0.0, 0.0, 1.0]     # axis-aligned through 0: the plane is exact in both codes
