# Figures 5-8 of the 2018 study (Ramirez-Aragon et al., Materials 11:2341) with data:
# every factor of the paper on the monosized PSD (MP) -- timestep (setups 1-6), STL
# tolerance (2, 7-9), punch speed (14-17 and 2) -- every law, both simulators, plus a UD
# and ND subset on setup 17 for the PSD findings. All values SI.
#
# What runs (the `include` rules at the end; docs/study-file.md), chosen with
# `cohesion-study plan configs/figures.yaml --cost --jobs 2` to fit about an hour on
# 2 cores. Since YADE's contacts are compiled its job costs 4-10x LIGGGHTS's
# (docs/explanation/benchmarks.md), so:
#   - LIGGGHTS runs every MP setup except 10-13 with seed 1, and setup 17 with seeds 1
#     and 2 on MP, UD and ND;
#   - YADE runs seed 1 of the same MP setups but 14 and 15 (0.01 and 0.05 m/s: about 0.4
#     and 0.1 h per YADE job);
#   - setups 10-13 (0.1-5 mm/s: hours per YADE job, 0.1-6 h per LIGGGHTS job) are
#     cluster-scale and stay out; they are listed so that the setups table is the
#     paper's.
# The report marks every point that ran in one simulator only.
# The bed is settled once per setup timestep/tolerance, law and seed in LIGGGHTS and
# compacted in both codes (creation: shared, as configs/demo.yaml).
name: figures
description: >-
  Figures 5-8 of the 2018 study with data: every factor of Table 2 on MP (setups 1-9,
  14-17), every law, both simulators (YADE on the faster setups, seed 1), and setup 17
  on UD and ND in LIGGGHTS.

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
    count: 556
  UD:
    diameters: [0.0012, 0.0014, 0.0016, 0.0018, 0.0020, 0.0022, 0.0024, 0.0026, 0.0028, 0.0030]
    mass_distribution: uniform
    count: 922
  ND:
    diameters: [0.0012, 0.0014, 0.0016, 0.0018, 0.0020, 0.0022, 0.0024, 0.0026, 0.0028, 0.0030]
    mass_distribution: normal
    mean: 0.0021
    sd: 0.0004
    count: 698

setups:                         # paper Table 2; tolerance in metres (1.0e-5 = 0.01 mm)
  - {id: 1,  timestep: {MP: 1.0e-6,   UD: 5.0e-7,   ND: 5.0e-7},   rayleigh_percent: 5,  tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 2,  timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 3,  timestep: {MP: 3.125e-6, UD: 2.0e-6,   ND: 2.0e-6},   rayleigh_percent: 15, tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 4,  timestep: {MP: 4.0e-6,   UD: 2.5e-6,   ND: 2.5e-6},   rayleigh_percent: 20, tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 5,  timestep: {MP: 5.0e-6,   UD: 3.125e-6, ND: 3.125e-6}, rayleigh_percent: 25, tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 6,  timestep: {MP: 6.25e-6,  UD: 4.0e-6,   ND: 4.0e-6},   rayleigh_percent: 30, tolerance: 1.0e-5, punch_speed: 0.2}
  - {id: 7,  timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-6, punch_speed: 0.2}
  - {id: 8,  timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-4, punch_speed: 0.2}
  - {id: 9,  timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-3, punch_speed: 0.2}
  - {id: 10, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.0001}
  - {id: 11, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.0005}
  - {id: 12, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.001}
  - {id: 13, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.005}
  - {id: 14, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.01}
  - {id: 15, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.05}
  - {id: 16, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.1}
  - {id: 17, timestep: {MP: 2.0e-6,   UD: 1.0e-6,   ND: 1.0e-6},   rayleigh_percent: 10, tolerance: 1.0e-5, punch_speed: 0.5}

laws: [sjkr, sjkr2, linear]
simulators: [yade, liggghts]
seeds: [1, 2]

margins:                        # equivalence margins of the report (TOST)
  max_punch_force_percent: 5.0
  eliminated_contacts_points: 1.0
  porosity_points: 1.0

include:
  - {simulators: [liggghts], psds: [MP], setups: [1, 2, 3, 4, 5, 6, 7, 8, 9, 14, 15, 16], seeds: [1],
     note: "LIGGGHTS: seed 1 on every factor setup, seeds 1 and 2 on setup 17"}
  - {simulators: [liggghts], psds: [MP, UD, ND], setups: [17],
     note: "UD and ND in LIGGGHTS only: the PSD findings compare PSDs within one code"}
  - {simulators: [yade], psds: [MP], setups: [1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 17], seeds: [1],
     note: "YADE: seed 1 on every factor setup but the slow speeds 14 and 15"}
