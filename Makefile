# Interject: `make run` starts the main job, `make test` runs every test suite.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH ?=
# pytest-xdist workers for the Python suites: one per core (tests that need a port, a database or a browser
# each take their own).
TEST_WORKERS ?= auto
# The browser app (frontend/): rebuilt into frontend/dist only when a source changed (the stamp lives in dist).
FRONTEND_STAMP := frontend/dist/.built
NODE_STAMP := frontend/node_modules/.installed
FRONTEND_SOURCES := $(shell find frontend/src frontend/scripts -type f) frontend/index.html \
	frontend/package.json frontend/tsconfig.json frontend/vite.config.ts

.PHONY: provision setup frontend run test test-frontend test-python test-expensive test-ci-subset scale-test bench lint \
	format clean

# The system software the tests need (Chromium, nginx, Node.js, a running PostgreSQL): installs what is
# missing when run as root, otherwise prints the command to run (deploy/provision.sh).
provision:
	deploy/provision.sh

setup: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c requirements.lock -e ".[dev]"
	touch $(STAMP)

frontend: $(FRONTEND_STAMP)

$(NODE_STAMP): frontend/package.json frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund
	touch $(NODE_STAMP)

$(FRONTEND_STAMP): $(NODE_STAMP) $(FRONTEND_SOURCES)
	cd frontend && npm run build
	touch $(FRONTEND_STAMP)

run: setup frontend
	$(VENV)/bin/interject serve --protocol study_protocols/demo.yaml --host 127.0.0.1 --port 8000

test: test-frontend test-python

test-frontend: provision $(NODE_STAMP)
	cd frontend && npm test

test-python: provision setup frontend
	$(VENV)/bin/pytest -n $(TEST_WORKERS) --durations=15

# Every expensive test (the 100-seed fast-road equivalence, the full regenerations of committed results): run it
# before a change to the road, the models or the committed results.
test-expensive: setup
	INTERJECT_EXPENSIVE=1 $(VENV)/bin/pytest -m expensive -n $(TEST_WORKERS)

# The fixed part of the expensive tests that CI runs (marker ci_subset; tests/conftest.py says which).
test-ci-subset: setup
	INTERJECT_EXPENSIVE=1 $(VENV)/bin/pytest -m ci_subset -n $(TEST_WORKERS)

# Two server instances on the local PostgreSQL behind nginx (apt-get install -y nginx), simulated
# participants, one instance SIGKILLed mid-study; figures in var/scale/scale_test.json (tests/deploy/test_scale.py).
scale-test: setup
	INTERJECT_SCALE=1 $(VENV)/bin/pytest -m scale -s tests/deploy

# The network bench drives the browser app in Chromium: it needs the build.
bench: setup frontend
	$(VENV)/bin/interject bench $(BENCH)

lint: setup $(NODE_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	cd frontend && npm run lint

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf $(VENV) var .pytest_cache .ruff_cache .mypy_cache frontend/dist frontend/node_modules

# The container image built and run (tests/deploy/test_image.py): a Docker engine of its own unless one
# answers (deploy/image/engine.sh, stopped again afterwards), base images from Debian packages
# (deploy/image/build_bases.sh), the Dockerfile built on them, one container on the local PostgreSQL, and
# docker-compose.yml with one of two app containers SIGKILLed. As root; needs docker.io, docker-compose,
# debootstrap and npm. Figures in var/image/. IMAGE_BUILD=--no-cache rebuilds every step.
# Debian's docker CLI builds with BuildKit by itself; another one needs the buildx plugin.
DOCKER ?= $(shell docker buildx version >/dev/null 2>&1 || ! test -x /usr/bin/docker && echo docker || echo /usr/bin/docker)
IMAGE_BUILD ?=
.PHONY: image-test image-clean

image-test: setup
	deploy/provision.sh --image
	@host=$$(DOCKER=$(DOCKER) deploy/image/engine.sh start) || exit 1; \
	export DOCKER=$(DOCKER) DOCKER_HOST=$$host; status=0; \
	{ deploy/image/build_bases.sh && $(PY) -m tests.deploy.image build $(IMAGE_BUILD) && \
	  INTERJECT_IMAGE=1 $(VENV)/bin/pytest -m image -s tests/deploy; } || status=$$?; \
	DOCKER=$(DOCKER) deploy/image/engine.sh stop; exit $$status

# Deletes the engine's images and build cache (several GB under /var/lib/interject-image).
image-clean:
	DOCKER=$(DOCKER) deploy/image/engine.sh purge
