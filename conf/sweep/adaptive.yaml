# The robust design optimisation, adaptively (docs/ADAPTIVE.md), the main job: the robust
# optimum of each case, certified within delta of the best of the whole grid and of the
# refinement lattice around every design in contention, at a stated probability, within a
# budget of runs.  Same problem as sweep=robust: maximise E{pi_imp} subject to
# E{pi_elec} <= c_elec; the grid is the paper's 13 x 20.  Two stages: a screening of every
# grid design on 2-point nets, then a selection on fresh 16-point nets.
defaults:
  - adaptive_schema  # the kind's keys and types (pipeline/studies/adaptive/conf.py)
  - /paper@_here_: study  # the paper's grid, cases, bound and fixed values (conf/paper/study.yaml)
  - _self_

name: adaptive
kind: adaptive
box: {}                 # {stiffness_ratio: [lo, hi], gap: [lo, hi]}; default: the grid's range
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
indifference: 10.0      # W, delta: designs within delta of the best count as equally good
pcs: 0.95               # the certificate's probability (alpha = 0.05)
alpha_split: {screen: 0.4, rescreen: 0.0, select: 0.6, confirm: 0.0}  # alpha's shares among the stages (0: left out)
refine_after: screen    # the stage whose designs in contention bring the refinement lattice
feasible_share: 0.15    # of each stage's share: its feasibility bounds (the rest: comparisons)
elec_tolerance: 0.05    # W, eps: a design with E{pi_elec} within eps of c_elec may go either way
max_runs: 26000         # per case, the grid study's
refine_levels: 1        # halvings of the grid's spacing around the designs in contention
chunks: {case: 1, design: 32, sample: 256}       # storage chunks of the cube
