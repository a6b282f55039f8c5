#!/usr/bin/env bash
# Install what a single-node SLURM needs (Debian/Ubuntu packages), if it is missing: the
# tests marked `slurm` start one (tests/helpers/slurm.py).  Needs root; does nothing if the
# daemons are already there.
set -euo pipefail
PACKAGES=(slurmd slurmctld slurm-client munge)
if command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
    && command -v sbatch >/dev/null && command -v munged >/dev/null; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null; then
  echo "install_slurm: needs root and apt-get to install ${PACKAGES[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get install -y -q "${PACKAGES[@]}" >/dev/null \
  || { apt-get update -q >/dev/null && apt-get install -y -q "${PACKAGES[@]}" >/dev/null; }
