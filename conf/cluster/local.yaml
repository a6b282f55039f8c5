# A LocalCluster inside the job: one single-threaded worker process per core.
kind: local
n_workers: null            # null: one per core
dashboard_address: "127.0.0.1:8787"  # loopback; ":8787" opens it on every interface; null: none
