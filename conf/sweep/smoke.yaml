# A small robust-shaped sweep: 3 x 3 designs, three cases, 8 samples (153 runs).
defaults:
  - robust
  - _self_

name: smoke
stiffness_ratio: [957, 1580, 2360]
gap: [0.006, 0.011, 0.018]
select: [deterministic, ki_ci, kh1_04]
samples: 8
sampling: mc   # plain draws: its few samples need not come in whole replicates
chunks: {case: 1, stiffness_ratio: 1, gap: 3, sample: 8}
