# Interject with PostgreSQL: `docker compose up -d` (see README.md, "Deployment", and docs/deployment.md).
#   db       PostgreSQL 17, data in the `pgdata` volume, healthy once it accepts connections
#   migrate  one-shot `interject db upgrade` before any app instance starts
#   app      the study server; `--scale app=N` runs N instances (episodes move between them by lease)
#   proxy    nginx in front of every instance (`--profile proxy`), WebSocket upgrade, no sticky sessions
# Settings are INTERJECT_* environment variables (backend/server/settings.py); put them in a `.env` file
# next to this one (deploy/env.example lists them). The project name comes from COMPOSE_PROJECT_NAME there,
# not from a top-level `name:`, which Compose v1 (Debian's docker-compose) refuses.

x-interject-environment: &interject-environment
  INTERJECT_DATABASE_URL: postgresql://interject:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@db:5432/interject
  INTERJECT_ADMIN_TOKEN: ${INTERJECT_ADMIN_TOKEN:?set INTERJECT_ADMIN_TOKEN (at least 32 random characters)}
  INTERJECT_PUBLIC_URL: ${INTERJECT_PUBLIC_URL:?set INTERJECT_PUBLIC_URL (the https address participants open)}
  INTERJECT_ALLOW_INSECURE_HTTP: ${INTERJECT_ALLOW_INSECURE_HTTP:-false}
  INTERJECT_PROTOCOL_PATH: /app/study_protocols/${INTERJECT_PROTOCOL:-demo.yaml}
  INTERJECT_EPISODE_WORKERS: ${INTERJECT_EPISODE_WORKERS:-0}
  # A dead instance's participants resume elsewhere once its lease ends: renewed every 2 s, gone within 6 s.
  INTERJECT_EPISODE_LEASE_S: ${INTERJECT_EPISODE_LEASE_S:-6}
  # Only the proxy reaches the instances (their ports are published on the host's loopback only), so its
  # X-Forwarded-For names the participant: the per-address limits count people, not the proxy.
  INTERJECT_FORWARDED_ALLOW_IPS: ${INTERJECT_FORWARDED_ALLOW_IPS:-*}

services:
  db:
    image: postgres:17.6-bookworm
    environment:
      POSTGRES_DB: interject
      POSTGRES_USER: interject
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U interject -d interject"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  migrate:
    image: interject:${INTERJECT_IMAGE_TAG:-latest}
    build:
      context: .
      dockerfile: Dockerfile
    command: ["interject", "db", "upgrade"]
    environment: *interject-environment
    depends_on:
      db:
        condition: service_healthy
    restart: "no"

  app:
    image: interject:${INTERJECT_IMAGE_TAG:-latest}
    build:
      context: .
      dockerfile: Dockerfile
    command: ["interject", "serve"]
    environment: *interject-environment
    depends_on:
      db:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    # One loopback port per instance (8000, 8001, ...) for checks without the proxy.
    ports:
      - "127.0.0.1:${INTERJECT_APP_PORTS:-8000-8009}:8000"
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=2)"
      interval: 10s
      timeout: 3s
      retries: 3
      start_period: 60s
    stop_grace_period: 30s
    restart: unless-stopped

  proxy:
    image: nginx:1.27-bookworm
    profiles: ["proxy"]
    environment:
      INTERJECT_LISTEN: "80"
      INTERJECT_UPSTREAM_SERVERS: "server app:8000 max_fails=1 fail_timeout=5s;"
    volumes:
      - ./deploy/nginx/interject.conf.template:/etc/nginx/templates/default.conf.template:ro
    ports:
      - "${INTERJECT_HTTP_PORT:-8080}:80"
    depends_on:
      app:
        condition: service_healthy
    restart: unless-stopped

volumes:
  pgdata:
