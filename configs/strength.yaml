# The compact's strength (issue 21, item 4): setup 17 (0.5 m/s) on both monosized
# geometries - the paper's 556 spheres of 2.1 mm (MP) and the geometry-consistent 346
# (MP346: the 8 mm compaction then reaches the paper's 44.7 % porosity,
# configs/study_2018_consistent.yaml) - every law, both codes, one shared settled bed
# per PSD, law and seed, three seeds; every job ends with the diametral (Brazilian) test
# of its ejected compact (process.strength: docs/explanation/strength.md).
# All values SI: metres, seconds, kilograms, pascals, J/m^3.
name: strength
description: >-
  The diametral test after die compaction: setup 17 on MP (556) and MP346, every law,
  both simulators, creation shared, three seeds.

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
  strength:                     # the diametral test after the rest (defaults:
    platen_speed: 0.01          # each platen at 0.01 m/s towards the axis,
    force_fraction: 0.2         # until the force has fallen to a fifth of its peak
                                # (not the default half: this weak compact yields in a
                                # sawtooth whose dips reach half, docs/explanation/strength.md),
    max_strain: 0.2             # or the gap has closed by 20 % of the die diameter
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
    count: 556
  MP346:                        # geometry-consistent (configs/study_2018_consistent.yaml)
    diameters: [0.0021]
    mass_fractions: [1.0]
    count: 346

setups:                         # paper Table 2; tolerance in metres (1.0e-5 = 0.01 mm)
  - {id: 17, timestep: {MP: 2.0e-6, MP346: 2.0e-6}, rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.5}

laws: [sjkr, sjkr2, linear]
simulators: [yade, liggghts]
seeds: [1, 2, 3]

margins:                        # equivalence margins of the report (TOST)
  max_punch_force_percent: 5.0
  eliminated_contacts_points: 1.0
  porosity_points: 1.0
