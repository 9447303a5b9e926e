#!/usr/bin/env bash
# Provision a machine for Interject's test suites: the system software that pip and npm cannot install.
#
#   Python 3.11 with venv   the project's interpreter (make setup builds .venv from it)
#   PostgreSQL on :5432     the server tests run every database test on SQLite and on PostgreSQL
#   Chromium                the browser tests (tests/e2e) drive /usr/bin/chromium through Playwright
#   nginx                   the deployment tests check the proxy template; the scale test runs it
#   Node.js >= 20.19, npm   the browser app's build and its Vitest suite (frontend/package.json's engines)
#
# Whatever is present is left alone, so a provisioned machine passes in well under a second. As root the
# script installs what is missing (Debian's packages; Node.js from the npm registry, since bookworm's nodejs is
# 18) and starts a PostgreSQL that is installed but not answering. Otherwise it stops and prints the exact
# command that would do it. `make test` and `.ci/run` both call it; `--check` only reports; `--image` adds
# what `make image-test` needs (Debian's Docker engine and compose, debootstrap for the local base images).
set -euo pipefail

NODE_VERSION=20.20.2
check_only=false
image=false
for argument in "$@"; do
  case "$argument" in
    --check) check_only=true ;;
    --image) image=true ;;
    *) echo "usage: $0 [--check] [--image]" >&2; exit 2 ;;
  esac
done

node_ok() {
  command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 &&
    node -e 'const [a, b] = process.versions.node.split(".").map(Number); process.exit(a > 20 || (a === 20 && b >= 19) ? 0 : 1)'
}

postgres_answers() {
  command -v pg_isready >/dev/null 2>&1 && pg_isready -q -h 127.0.0.1 -p 5432
}

# What is missing: Debian packages to install, and whether Node.js and a running PostgreSQL are.
packages=()
command -v python3.11 >/dev/null 2>&1 && python3.11 -c 'import venv, ensurepip' 2>/dev/null ||
  packages+=(python3.11 python3.11-venv)
command -v chromium >/dev/null 2>&1 || packages+=(chromium)
command -v nginx >/dev/null 2>&1 || packages+=(nginx)
command -v pg_ctlcluster >/dev/null 2>&1 || packages+=(postgresql)
if $image; then
  [[ -x /usr/bin/docker && -x /usr/sbin/dockerd ]] || packages+=(docker.io)
  command -v docker-compose >/dev/null 2>&1 || packages+=(docker-compose)
  command -v debootstrap >/dev/null 2>&1 || packages+=(debootstrap)
fi
need_node=false
node_ok || need_node=true
if $need_node && ! command -v npm >/dev/null 2>&1; then packages+=(nodejs npm); fi
need_postgres=false
postgres_answers || need_postgres=true

if [[ ${#packages[@]} -eq 0 ]] && ! $need_node && ! $need_postgres; then
  exit 0
fi

missing="${packages[*]:-}"
$need_node && missing+=" node>=20.19"
$need_postgres && missing+=" postgresql-on-127.0.0.1:5432"
echo "provision: missing: ${missing# }" >&2
if $check_only; then
  exit 1
fi
if [[ $(id -u) -ne 0 ]]; then
  echo "provision: installing needs root; run: sudo $0 $*" >&2
  exit 1
fi

if [[ ${#packages[@]} -gt 0 ]]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${packages[@]}"
fi

if $need_node; then
  case "$(uname -m)" in
    x86_64) node_arch=x64 ;;
    aarch64) node_arch=arm64 ;;
    *) echo "provision: no Node.js build for $(uname -m)" >&2; exit 1 ;;
  esac
  # The official Node.js binary, published on the npm registry as node-linux-<arch>.
  npm install --global --prefix /usr/local --no-audit --no-fund "node-linux-${node_arch}@${NODE_VERSION}"
  hash -r
  node_ok || { echo "provision: Node.js >= 20.19 is still not the first node on PATH ($(command -v node))" >&2; exit 1; }
fi

if ! postgres_answers; then
  # The test suites connect as user postgres with trust authentication on 127.0.0.1 (tests/server/conftest.py).
  cluster_version=$(ls /etc/postgresql | sort -V | tail -n 1)
  pg_ctlcluster --skip-systemctl-redirect "$cluster_version" main start || true
  for _ in $(seq 30); do postgres_answers && break; sleep 1; done
  postgres_answers || { echo "provision: PostgreSQL does not answer on 127.0.0.1:5432" >&2; exit 1; }
fi
echo "provision: done (node $(node --version), $(chromium --version 2>/dev/null | head -n 1), $(nginx -v 2>&1))"
