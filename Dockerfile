# Interject study server: the browser app built with Node, then a slim Python runtime with the pinned CPU
# dependencies, the package (editable, so the checkout layout the server expects holds: study_protocols/,
# frontend/dist, models/pretrained/driving) and the shipped driving model. Build: docker compose build.
# The RUN and CMD lines are the README's "without Docker" commands (tests/deploy/test_dockerfile.py).

FROM node:20.19-bookworm-slim AS frontend
WORKDIR /app/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm AS runtime
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    INTERJECT_HOST=0.0.0.0 \
    INTERJECT_PORT=8000 \
    INTERJECT_VAR_DIR=/app/var
WORKDIR /app
# PyTorch's CPU build (no CUDA libraries) from the PyTorch index, pinned like pyproject.toml; its own layer.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
COPY pyproject.toml requirements.lock README.md ./
COPY backend/ backend/
COPY models/ models/
COPY analysis/ analysis/
COPY study_protocols/ study_protocols/
RUN pip install -c requirements.lock -e .
COPY --from=frontend /app/frontend/dist frontend/dist
RUN useradd --system --uid 10001 --home-dir /app interject && mkdir -p /app/var && chown interject /app/var
USER interject
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=2)"]
CMD ["interject", "serve"]
