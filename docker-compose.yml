# The service as three containers sharing one SQLite file on a volume:
#   migrate  applies the migrations and exits
#   api      the HTTP API (no workers of its own), started once migrate has succeeded
#   worker   training processes; scale with `docker compose up --scale worker=N`
# `docker compose up` then serves on http://localhost:8000. SQLite needs the volume on a
# local disk (WAL mode shares memory between the containers' processes; not over NFS).
x-mofql: &mofql
  build: .
  image: mofql:latest
  environment:
    MOFQL_DATABASE_URL: sqlite:////data/mofql.db
    MOFQL_TOKEN_REQUIRED: "${MOFQL_TOKEN_REQUIRED:-false}"
  volumes:
    - data:/data

services:
  migrate:
    <<: *mofql
    command: ["mofql", "db", "upgrade"]
    restart: "no"

  api:
    <<: *mofql
    command: ["mofql", "serve", "--no-upgrade", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    ports:
      - "8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz')"]
      interval: 10s
      timeout: 3s
      retries: 3
    restart: unless-stopped

  worker:
    <<: *mofql
    command: ["mofql", "worker", "--workers", "2"]
    depends_on:
      migrate:
        condition: service_completed_successfully
    stop_signal: SIGTERM
    stop_grace_period: 60s  # a stopping worker checkpoints its job and hands it back
    restart: unless-stopped

volumes:
  data: {}
