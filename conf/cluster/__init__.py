# Hydra configs: values only (a package so pkg://pipeline.conf finds them when installed).
