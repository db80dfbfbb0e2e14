#!/bin/bash
# A Driveway experiment in N shards with GNU parallel, on this machine or across machines,
# then merged:
#
#   deploy/parallel.sh experiment.toml results 8                        # here, 8 at a time
#   PARALLEL="--sshloginfile nodes.txt" deploy/parallel.sh exp.toml results 64  # on a cluster
#
# The one-liner it runs:
#   parallel driveway experiment EXP --shard {}/N --out OUT --jobs 1 ::: $(seq N) &&
#   driveway experiment merge OUT
# Across machines every node needs the binary, the experiment and its layouts at the same
# path, and OUT on a shared file system (or add --return/--transferfile to parallel).
set -euo pipefail
exp=${1:?usage: parallel.sh EXPERIMENT.toml OUT_DIR N [merge options...]}
out=${2:?usage: parallel.sh EXPERIMENT.toml OUT_DIR N [merge options...]}
n=${3:?usage: parallel.sh EXPERIMENT.toml OUT_DIR N [merge options...]}
shift 3
bin=${DRIVEWAY:-driveway}
parallel --halt now,fail=1 "$bin" experiment "$exp" --shard {}/"$n" --out "$out" --jobs 1 \
    ::: $(seq "$n") >&2
"$bin" experiment merge "$out" "$@"
