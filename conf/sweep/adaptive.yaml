# The robust design optimisation, adaptively (docs/ADAPTIVE.md), the main job: the robust
# optimum of each case, certified within delta of the best of the whole grid and of the
# refinement lattice around every design in contention, at a stated probability, within a
# budget of runs.  Same problem as sweep=robust: maximise E{pi_imp} subject to
# E{pi_elec} <= c_elec; the grid is the paper's 13 x 20.  Two stages: a screening of every
# grid design on 2-point nets, then a selection on fresh 16-point nets.
defaults:
  - adaptive_schema  # the kind's keys and types (pipeline/config.py)
  - _self_

name: adaptive
kind: adaptive
stiffness_ratio: [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]  # k_h1/m_h, rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014,
      0.016, 0.018, 0.020, 0.024, 0.028, 0.033, 0.038]  # g, m
box: {}                 # {stiffness_ratio: [lo, hi], gap: [lo, hi]}; default: the grid's range
cases:  # name: {field: {law, cov}}: the paper's four, of Gamma K_i, C_i and K_h1 (MODEL.md section 7)
  deterministic: {}
  ki_ci: {k_i: {cov: 0.1}, c_i: {cov: 0.1}}
  all_01: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.1}}   # the paper's all_0.1
  kh1_04: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.4}}   # the paper's kh1_0.4
uncertain: {}  # {field: {law, cov}}: laws every case has as well (a case's own win)
select: null  # the cases computed, in order (null: every case above)
seed: 20100             # the same keyed samples as sweep=robust: sample s is the same draw
sampling: rqmc          # replicates of scrambled Sobol nets (mc: plain draws, each sample a unit)
screen_points: 2        # rqmc: the points of a screening replicate (mc: every unit one sample)
screen_n0: 4            # the screening's first units per design
screen_looks: 8         # the screening's looks: its share of alpha is spent over them
rescreen_looks: 4       # the rescreening's looks, on the screening's schedule
select_at: 6            # the screening ends once at most this many designs are in play
points: 16              # rqmc: the points of a selection replicate, a power of 2
n0: 4                   # the selection's first units per design (replicates; mc: samples)
looks: 9                # the selection's looks
batch: 2                # units added per step of a schedule: at least batch ...
growth: 0.5             # ... or this fraction of the units so far
c_elec: 6.0             # W, the bound on E{pi_elec}
indifference: 10.0      # W, delta: designs within delta of the best count as equally good
pcs: 0.95               # the certificate's probability (alpha = 0.05)
alpha_split: {screen: 0.4, rescreen: 0.0, select: 0.6, confirm: 0.0}  # alpha's shares among the stages (0: left out)
refine_after: screen    # the stage whose designs in contention bring the refinement lattice
feasible_share: 0.15    # of each stage's share: its feasibility bounds (the rest: comparisons)
elec_tolerance: 0.05    # W, eps: a design with E{pi_elec} within eps of c_elec may go either way
max_runs: 26000         # per case, the grid study's
refine_levels: 1        # halvings of the grid's spacing around the designs in contention
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
chunks: {case: 1, design: 32, sample: 256}       # storage chunks of the cube
