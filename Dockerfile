# Interject study server: the browser app built with Node, then a slim Python runtime with the pinned CPU
# dependencies, the package (editable, so the checkout layout the server expects holds: study_protocols/,
# frontend/dist, models/pretrained/driving) and the shipped driving model. Build: docker compose build.
# The RUN and CMD lines are the README's "without Docker" commands (tests/deploy/test_dockerfile.py).
#
# The base images are build arguments (the official images by default); deploy/image/build_bases.sh makes
# equivalents from Debian packages for a machine that reaches no registry. The RUN lines that reach a
# package index mount optional BuildKit secrets (pip.conf, npmrc, ca-certificates.crt): a machine behind
# its own mirror or proxy passes its configuration with --secret (tests/deploy/image.py does), nothing of
# it stays in the image, and without them the mounts are skipped. BuildKit is Docker's builder since 23.0.
ARG NODE_IMAGE=node:20.19-bookworm-slim
ARG PYTHON_IMAGE=python:3.11-slim-bookworm

FROM ${NODE_IMAGE} AS frontend
WORKDIR /app/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN --mount=type=secret,id=npmrc,target=/root/.npmrc --mount=type=secret,id=ca-certificates.crt \
    npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM ${PYTHON_IMAGE} AS runtime
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
# PyTorch's CPU build (no CUDA libraries) from the PyTorch index, pinned like pyproject.toml; its own layer.
RUN --mount=type=secret,id=pip.conf,target=/etc/pip.conf --mount=type=secret,id=ca-certificates.crt \
    pip install --index-url ${TORCH_INDEX_URL} torch==2.13.0
COPY pyproject.toml requirements.lock README.md ./
COPY backend/ backend/
COPY models/ models/
COPY analysis/ analysis/
RUN --mount=type=secret,id=pip.conf,target=/etc/pip.conf --mount=type=secret,id=ca-certificates.crt \
    pip install -c requirements.lock -e .
# Protocols are data read at run time: after the install, so editing one rebuilds no dependency layer.
COPY study_protocols/ study_protocols/
COPY --from=frontend /app/frontend/dist frontend/dist
# The server's settings after the installs, so that changing one keeps their layers. The code is read-only to
# the server's user (its home, /app, too): only /app/var and /tmp are writable.
ENV INTERJECT_HOST=0.0.0.0 \
    INTERJECT_PORT=8000 \
    INTERJECT_VAR_DIR=/app/var \
    MPLCONFIGDIR=/tmp/matplotlib
RUN useradd --system --uid 10001 --home-dir /app interject && mkdir -p /app/var && chown interject /app/var
USER interject
EXPOSE 8000
# The port the server listens on (INTERJECT_PORT), so the check holds when a deployment moves it.
HEALTHCHECK --interval=10s --timeout=3s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/api/v1/health' % os.environ['INTERJECT_PORT'], timeout=2)"]
CMD ["interject", "serve"]
