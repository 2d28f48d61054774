# Head-on impact of two glass spheres (r = 10 mm) at +-5 m/s with LIGGGHTS's sjkr2
# cohesion. Units: SI (m, s, kg, Pa, J/m^3).
# Hertz estimate: contact time ~44 us, max overlap ~0.15 mm, peak force ~4.4 kN;
# the cohesion force at the peak (k 4 pi R* delta) is ~0.6 % of it.
law: sjkr2
friction_cap: null            # null: the law's default (sjkr2 -> hertz_minus_cohesion)
dt: 1.0e-7                    # ~0.8 % of the Rayleigh time (1.24e-5 s)
duration: 1.0e-4              # 1000 steps: approach 20 us, contact ~44 us, separation
output_interval: 1.0e-7       # every step
restitution: 0.9
friction: 0.5
cohesion_energy_density: 3.0e+6
gravity: [0.0, 0.0, 0.0]
materials:
  glass: {young: 4.8e+10, poisson: 0.25, density: 2500.0}
bodies:
  - shape: sphere
    radius: 0.01
    material: glass
    position: [-0.0101, 0.0, 0.0]
    velocity: [5.0, 0.0, 0.0]
  - shape: sphere
    radius: 0.01
    material: glass
    position: [0.0101, 0.0, 0.0]
    velocity: [-5.0, 0.0, 0.0]
