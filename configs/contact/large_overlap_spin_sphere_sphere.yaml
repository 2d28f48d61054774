# Two soft cohesive spheres (r = 1 mm, E 1e6 Pa) held together at a large overlap,
# delta/r = 0.301, by sjkr cohesion: the Hertz repulsion at that overlap balances
# k A (laws.equilibrium_overlap("sjkr", 9.5e4, Y*, r, r) = 0.30123 mm; the centres
# start r - delta/2 from the origin). They slide past each other (+-5 cm/s along y)
# and spin about z: the tangential spring and the spins oscillate at an almost
# constant overlap while the contact sticks. Here YADE's default kinematics
# (avoidGranularRatcheting) would scale the shear increment by (2r)/(2r - delta)
# = 1.18 and take the full radius as the spins' lever. Units: SI.
law: sjkr
friction_cap: hertz           # mu F_HM: at equilibrium F_HM - F_coh is ~0
dt: 4.0e-7                    # ~0.15 % of the Rayleigh time (2.7e-4 s)
duration: 8.0e-4              # 2000 steps
output_interval: 8.0e-7
restitution: 0.5
friction: 0.5
cohesion_energy_density: 9.5e+4
gravity: [0.0, 0.0, 0.0]
materials:
  soft: {young: 1.0e+6, poisson: 0.25, density: 2500.0}
bodies:
  - shape: sphere
    radius: 0.001
    material: soft
    position: [-0.0008493854559679264, 0.0, 0.0]
    velocity: [0.0, 0.05, 0.0]
    angular_velocity: [0.0, 0.0, 50.0]
  - shape: sphere
    radius: 0.001
    material: soft
    position: [0.0008493854559679264, 0.0, 0.0]
    velocity: [0.0, -0.05, 0.0]
    angular_velocity: [0.0, 0.0, 50.0]
