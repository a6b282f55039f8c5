# No Dask: run every block in this process, one after the other (debugging, test oracle).
kind: serial
