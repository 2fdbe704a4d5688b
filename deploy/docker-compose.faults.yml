# Override of docker-compose.yml for deploy/fault-schedule.py (make fault-schedule): the
# learner's /var/lib/soaprl (its run dir is /var/lib/soaprl/run) is a host directory instead of
# the named volume. The script mounts a small tmpfs there (owned by the image's user, 10001),
# so it can fill the learner's disk from the host and read checkpoints and progress.csv
# directly; a host mount outlives container restarts, which a compose tmpfs would not.
#
#   SOAPRL_FAULT_RUN_DIR  the host directory (required; the script sets it)
#
#   docker-compose -p soaprl-faults -f deploy/docker-compose.yml -f deploy/docker-compose.faults.yml up -d
# Compose merges volumes by their path in the container, so this entry replaces `runs:`.
version: "2.4"

services:
  learner:
    volumes:
      - ${SOAPRL_FAULT_RUN_DIR:?set SOAPRL_FAULT_RUN_DIR to the host directory of the learner's run dir (deploy/fault-schedule.py does)}:/var/lib/soaprl
