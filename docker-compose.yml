# gridplan scaled out: the API and N Celery workers on Redis, jobs in PostgreSQL.
#   docker compose up -d --build --scale worker=4
# tests/service/test_celery.py runs these same commands and settings as processes;
# keep the two in step (tests/service/test_compose.py checks it).

x-gridplan-env: &gridplan-env
  GRIDPLAN_QUEUE: celery
  GRIDPLAN_DATABASE_URL: postgresql+psycopg://gridplan:gridplan@postgres:5432/gridplan
  GRIDPLAN_BROKER_URL: redis://redis:6379/0
  # recovery of a lost worker's job rests on leases (GRIDPLAN_LEASE_S, default 15 s);
  # the broker's visibility timeout is only a backstop
  GRIDPLAN_VISIBILITY_TIMEOUT_S: "300"
  GRIDPLAN_MAX_TIMEOUT_S: "120"
  GRIDPLAN_LOG_LEVEL: info

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: gridplan
      POSTGRES_PASSWORD: gridplan
      POSTGRES_DB: gridplan
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U gridplan -d gridplan"]
      interval: 5s
      timeout: 5s
      retries: 20

  redis:
    image: redis:7
    # append-only file: queued job ids survive a Redis restart
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 5s
      retries: 20

  migrate:
    build: .
    image: gridplan:latest
    command: ["gridplan", "db", "upgrade"]
    environment: *gridplan-env
    restart: "no"
    depends_on:
      postgres:
        condition: service_healthy

  api:
    image: gridplan:latest
    command: ["gridplan", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: *gridplan-env
    ports:
      - "8000:8000"
    restart: unless-stopped
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5

  worker:
    image: gridplan:latest
    command: ["gridplan", "worker"]
    environment:
      <<: *gridplan-env
      GRIDPLAN_WORKERS: "2"
    restart: unless-stopped
    # SIGTERM lets a worker finish its job; a job cut off anyway runs again once its lease runs out
    stop_grace_period: 130s
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      # node names are unique per process (gridplan-<pid>-<random>@<host>): ask for any on this host
      test: ["CMD-SHELL", "celery --broker \"$$GRIDPLAN_BROKER_URL\" inspect ping --timeout 5 | grep -q \"@$$HOSTNAME\""]
      interval: 30s
      timeout: 15s
      retries: 3

volumes:
  pgdata:
  redisdata:
