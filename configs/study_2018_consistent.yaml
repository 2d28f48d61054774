# A geometry-consistent variant of the demo (configs/demo.yaml): the same die, punch
# schedule, materials, laws and seeds, with as many monosized spheres as make the
# compaction reach the paper's porosity. All values SI.
#
# Why: the paper's MP porosities (54.5 % before, 44.7 % after compaction, setup 16) cannot
# hold for 556 spheres of 2.1 mm in its die: they hold 556 x pi/6 x 2.1^3 = 2696 mm^3 of
# solid, 88.8 % of the 8 mm cavity (the 74-gon die of 379.68 mm^2 x 8 mm = 3037.4 mm^3), so
# the porosity at 8 mm cannot exceed 11.2 % (README, "Porosity, every definition").
# Which number to change: the punch schedule is confirmed twice by the paper (its text,
# and Table 2's simulated times, which are (25 - 8 + 16 - 8) mm / v + 0.05 s), the die
# diameter and the particle size are stated once each, and so is the count. We keep the
# die, the size and the schedule and derive the count from the final porosity:
#   N = (1 - 0.447) x 3037.4 mm^3 / 4.8490 mm^3 = 346.4  ->  346 spheres,
# 44.8 % porosity at 8 mm without overlaps. (Keeping 556 spheres instead needs a
# 12.84 mm compaction gap: 2696 / (0.553 x 379.68).) Poured, the 346 spheres give the
# paper's initial 54.5 % if their bed is 2696 x 346/556 / (0.455 x 379.68) = 9.7 mm
# high; the report measures what they give.
# Run with the demo (setup 17, MP, every law, both simulators, seeds 1 and 2, the bed
# settled once in LIGGGHTS): README, "A geometry-consistent variant".
name: demo-consistent
description: >-
  The demo with 346 instead of 556 monosized spheres, so that the 8 mm compaction
  reaches the paper's 44.7 % porosity (derivation at the top of the file).

materials:                      # paper Table 1
  material1: {density: 3500, young: 2.5e8, poisson: 0.25}
  material2: {density: 3000, young: 2.5e8, poisson: 0.25}
  wall:      {density: 8000, young: 2.0e8, poisson: 0.25}
mixture: {material1: 0.8, material2: 0.2}   # mass fractions of the particles
wall_material: wall

interactions:                   # paper §2.2: every pair
  friction: 0.5                 # static friction coefficient
  restitution: 0.2
  rolling_friction: 0.0         # ignored in the study
  cohesion_energy_density: 3.0e6   # J/m^3, particle-particle only
  wall_cohesion: false

geometry:                       # paper Figure 1
  die_diameter: 0.022           # matrix cavity
  die_height: 0.030             # matrix wall above the lower punch face (not given; > 25 mm)
  punch_diameter: 0.022
  initial_gap: 0.025            # upper punch 25 mm above the lower punch at the start
  axial_divisions: 1

factory:                        # cylindrical factory inside the die, below the upper punch
  diameter: 0.020               # inside the coarsest (1 mm tolerance, 8-sided) die polygon
  bottom: 0.0
  top: 0.025
  clearance: 2.0e-5             # created particles keep 0.02 mm apart

process:
  gravity: [0.0, 0.0, -9.81]
  compaction_gap: 0.008         # punch moves down to an 8 mm gap ...
  retraction_gap: 0.016         # ... and back up to 16 mm, then the matrix is removed
  rest_time: 0.05
  save_interval: 0.001
  contact_times: [0.01, 0.05]   # contacts counted 0.01 s and 0.05 s after matrix removal
  creation: shared              # settled once (in settle_simulator), compacted in both;
                                # `per-simulator` settles in each code, as the paper
  settle_simulator: liggghts    # who settles the bed when creation is shared
  settling_cohesion: true       # the law acts from creation on, as in the paper
  settling:                     # settle until the bed is at rest (README, "Settling"), then
    until: rest                 # the punch moves; `until: time` settles exactly max_time
    kinetic_energy_ratio: 1.0e-4  # at rest: kinetic energy <= 1e-4 x sum(m g d) (MP: 2 mm/s rms)
    check_interval: 0.005       # checked every 5 ms of simulated time ...
    min_time: 0.02              # ... from 0.02 s on (the pour has started) ...
    max_time: 0.2               # ... until 0.2 s at the latest (recorded as not at rest)

psds:                           # reconstructed from the paper: README, "Particle lists"
  MP:
    diameters: [0.0021]
    mass_fractions: [1.0]
    count: 346                  # the paper: 556 (derivation at the top of the file)

setups:                         # paper Table 2; tolerance in metres (1.0e-5 = 0.01 mm)
  - {id: 17, timestep: {MP: 2.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.5}

laws: [sjkr, sjkr2, linear]
simulators: [yade, liggghts]
seeds: [1, 2]

margins:                        # equivalence margins of the report (TOST)
  max_punch_force_percent: 5.0
  eliminated_contacts_points: 1.0
  porosity_points: 1.0
