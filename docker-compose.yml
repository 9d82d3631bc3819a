# PostgreSQL + one API process + N workers (scale with --scale worker=N).
# Written for Docker Compose v2; not run where it was written (no Docker engine).
#   docker compose up -d db
#   TOKEN=$(docker compose run --rm api token create --name it --role admin)
#   docker compose up -d --scale worker=3
#   curl -s -H "Authorization: Bearer $TOKEN" localhost:8080/v1/workers
# (The API listens on 0.0.0.0, so it refuses to start until a token exists.)
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: musclefeas
      POSTGRES_PASSWORD: musclefeas
      POSTGRES_DB: musclefeas
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U musclefeas -d musclefeas"]
      interval: 2s
      timeout: 3s
      retries: 30

  api:
    build: .
    command: ["serve", "--workers", "0"]
    environment:
      MUSCLEFEAS_DATABASE: postgres://musclefeas:musclefeas@db:5432/musclefeas
      MUSCLEFEAS_LISTEN: 0.0.0.0:8080
      MUSCLEFEAS_DB_MAX_CONNECTIONS: "16"
    ports:
      - "8080:8080"
    restart: on-failure
    depends_on:
      db:
        condition: service_healthy

  worker:
    build: .
    command: ["worker"]
    # SIGTERM drains: the current chunk is released for another worker.
    stop_grace_period: 30s
    environment:
      MUSCLEFEAS_DATABASE: postgres://musclefeas:musclefeas@db:5432/musclefeas
      MUSCLEFEAS_DB_MAX_CONNECTIONS: "4"
    # The image's HEALTHCHECK probes HTTP, which workers do not serve.
    healthcheck:
      disable: true
    depends_on:
      db:
        condition: service_healthy
    deploy:
      replicas: 2

volumes:
  pgdata:
