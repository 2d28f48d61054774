# A spinning glass sphere (r = 10 mm) hitting a steel wall obliquely: 2 m/s into
# the wall, 3 m/s along it, backspin about y. Sliding then (possibly) rolling.
# Cohesion is off on walls by default. Units: SI.
law: linear
friction_cap: null            # null: the law's default (linear -> hertz)
dt: 1.0e-7
duration: 1.5e-4              # 1500 steps
output_interval: 2.0e-7
restitution: 0.7
friction: 0.3
cohesion_energy_density: 3.0e+6
gravity: [0.0, 0.0, 0.0]
materials:
  glass: {young: 4.8e+10, poisson: 0.25, density: 2500.0}
  steel: {young: 2.0e+11, poisson: 0.3, density: 7800.0}
bodies:
  - shape: sphere
    radius: 0.01
    material: glass
    position: [0.0, 0.0, 0.01005]
    velocity: [3.0, 0.0, -2.0]
    angular_velocity: [0.0, -200.0, 0.0]
  - shape: wall
    material: steel
    point: [0.0, 0.0, 0.0]
    normal: [0.0, 0.0, 1.0]
