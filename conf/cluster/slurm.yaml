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
dry_run: false
worker_timeout: 60         # s: for the first worker job to start
