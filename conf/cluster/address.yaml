# A running `dask scheduler` (and its workers): python -m pipeline cluster=address
# cluster.address=tcp://HOST:8786.  Setting cluster.address alone does the same.
kind: address
address: null
worker_timeout: 60         # s: to reach the scheduler, then for its first worker
