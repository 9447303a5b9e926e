#!/usr/bin/env bash
# A Docker engine of its own for `make image-test`: `engine.sh start` prints the DOCKER_HOST to use and
# starts dockerd there unless one answers already; `engine.sh stop` stops only a dockerd this script started;
# `engine.sh purge` stops it and deletes its images and build cache (make image-clean).
# The sandbox's engine runs without iptables and without the default bridge (--bridge=none); user-defined
# networks (compose's) still work. overlay2 is tried first, vfs (a full copy per layer) if overlay2 fails;
# INTERJECT_IMAGE_STORAGE names the drivers to try instead.
set -euo pipefail

WORK=${INTERJECT_IMAGE_WORK:-/var/lib/interject-image}
RUN=${INTERJECT_IMAGE_RUN:-/run/interject-image}
SOCKET=$RUN/docker.sock
DOCKER=${DOCKER:-docker}
export DOCKER_HOST=unix://$SOCKET

answers() { "$DOCKER" version --format '{{.Server.Version}}' >/dev/null 2>&1; }

start_with() { # storage driver
  mkdir -p "$WORK" "$RUN"
  dockerd --host "$DOCKER_HOST" --data-root "$WORK/docker-$1" --exec-root "$RUN/exec" \
    --pidfile "$RUN/dockerd.pid" --iptables=false --bridge=none --storage-driver="$1" \
    >"$RUN/dockerd-$1.log" 2>&1 &
  echo $! >"$RUN/started.pid"
  for _ in $(seq 60); do
    answers && return 0
    kill -0 "$(cat "$RUN/started.pid")" 2>/dev/null || break
    sleep 1
  done
  echo "dockerd --storage-driver=$1 did not start:" >&2
  tail -5 "$RUN/dockerd-$1.log" >&2
  stop
  unmount_under "$WORK/docker-$1"
  return 1
}

# A dockerd that failed to start leaves its data root mounted on itself.
unmount_under() {
  awk -v root="$1" '$2 == root || index($2, root "/") == 1 { print $2 }' /proc/mounts | sort -r |
    while read -r mount; do umount "$mount"; done
}

stop() {
  [[ -f $RUN/started.pid ]] || return 0
  local pid
  pid=$(cat "$RUN/started.pid")
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid"
    for _ in $(seq 30); do kill -0 "$pid" 2>/dev/null || break; sleep 1; done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid"
  fi
  rm -f "$RUN/started.pid"
}

case ${1:-} in
  start)
    if ! answers; then
      command -v dockerd >/dev/null || { echo "no dockerd: apt-get install -y docker.io" >&2; exit 1; }
      started=false
      for driver in ${INTERJECT_IMAGE_STORAGE:-overlay2 vfs}; do
        start_with "$driver" >&2 && { started=true; break; }
      done
      $started || exit 1
    fi
    echo "$DOCKER_HOST"
    ;;
  stop) stop ;;
  purge)
    stop
    if answers; then
      echo "a dockerd this script did not start answers at $DOCKER_HOST: stop it first" >&2
      exit 1
    fi
    unmount_under "$WORK"
    rm -rf "$WORK"
    ;;
  *) echo "usage: $0 start|stop|purge" >&2; exit 2 ;;
esac
