# The paper's name for the parameter study (conf/sweep/parameters.yaml): the same 20,000
# runs, stored as results/sensitivity-<hash>.zarr.
defaults:
  - parameters
  - _self_

name: sensitivity
