# dask_jobqueue.SLURMCluster (pip install '.[slurm]'): one single-threaded worker per job.
# python -m pipeline cluster=slurm cluster.queue=short cluster.dry_run=true prints the job
# script and exits.
kind: slurm
n_workers: 4               # jobs
queue: null
account: null
cores: 1
processes: 1
memory: 4GB
walltime: "01:00:00"        # each job's; a study may outlast it: ended jobs are replaced
lifetime: null             # a worker leaves its job then: null = walltime less a margin; 0 = never
interface: null            # network interface of scheduler and workers, e.g. ib0
job_extra_directives: []
dashboard_address: "127.0.0.1:8787"  # loopback (an SSH tunnel reaches it); ":8787" every interface
tls: false                 # TLS with self-signed certificates made for the run (docs/OPERATIONS.md)
tls_dir: ~/.cache/vibro-rdo/tls  # where the workers read them: a directory their nodes see
dry_run: false
worker_timeout: 60         # s: for the first worker job to start
