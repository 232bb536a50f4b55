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

# --- profile "scale": PostgreSQL, a Ray cluster, and the service on them --------------
# `docker compose --profile scale up` also starts these: the same API on port 8001 over
# PostgreSQL, and one dispatcher that runs every job as a task on the Ray cluster
# (`--scale ray-worker=N` for more Ray workers). See docs/deployment.md.
x-scale: &scale
  image: mofql:latest
  build: .
  profiles: ["scale"]
  environment: &scale-env
    MOFQL_DATABASE_URL: postgresql+psycopg://mofql:mofql@postgres:5432/mofql
    MOFQL_TOKEN_REQUIRED: "${MOFQL_TOKEN_REQUIRED:-false}"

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

  postgres:
    image: postgres:16
    profiles: ["scale"]
    environment:
      POSTGRES_USER: mofql
      POSTGRES_PASSWORD: mofql
      POSTGRES_DB: mofql
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "mofql"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  ray-head:
    <<: *scale
    command: ["ray", "start", "--head", "--port=6379", "--num-cpus=0", "--include-dashboard=false", "--block"]
    shm_size: 2gb

  ray-worker:
    <<: *scale
    command: ["ray", "start", "--address=ray-head:6379", "--block"]
    depends_on:
      - ray-head
    shm_size: 2gb

  migrate-pg:
    <<: *scale
    command: ["mofql", "db", "upgrade"]
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  api-pg:
    <<: *scale
    command: ["mofql", "serve", "--no-upgrade", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    ports:
      - "8001:8000"
    depends_on:
      migrate-pg:
        condition: service_completed_successfully
    restart: unless-stopped

  dispatcher:
    <<: *scale
    command: ["mofql", "worker"]
    environment:
      <<: *scale-env
      MOFQL_EXECUTOR: ray
      MOFQL_RAY_ADDRESS: ray-head:6379
    depends_on:
      migrate-pg:
        condition: service_completed_successfully
      ray-head:
        condition: service_started
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  data: {}
  pgdata: {}
