# A LocalCluster inside the job: one single-threaded worker process per core.
kind: local
n_workers: null            # null: one per core
dashboard_address: ":8787"
