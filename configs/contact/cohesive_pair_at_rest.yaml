# Two cohesive spheres at rest, just touching (the 2018 study's MP material:
# d = 2.1 mm, rho 3500, E 2.5e8, nu 0.25, k 3e6, e 0.2, mu 0.5). Cohesion pulls
# them together; they settle where Hertz repulsion balances cohesion:
# laws.equilibrium_overlap("sjkr2", 3e6, Y*, r, r) = 23.6 um (2.2 % of r).
# Units: SI.
law: sjkr2
friction_cap: null
dt: 1.0e-6                    # ~5 % of the Rayleigh time (2.13e-5 s)
duration: 2.0e-3              # 2000 steps
output_interval: 1.0e-5
restitution: 0.2
friction: 0.5
cohesion_energy_density: 3.0e+6
gravity: [0.0, 0.0, 0.0]
materials:
  mp: {young: 2.5e+8, poisson: 0.25, density: 3500.0}
bodies:
  - shape: sphere
    radius: 0.00105
    material: mp
    position: [-0.0010495, 0.0, 0.0]   # 1 um initial overlap
  - shape: sphere
    radius: 0.00105
    material: mp
    position: [0.0010495, 0.0, 0.0]
