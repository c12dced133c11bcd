# A lab-server deployment of the sweep service:
#   export POSTGRES_PASSWORD=...                   # required: there is no default password
#   docker-compose up -d --scale worker=4          # scheduler, workers, MLflow + PostgreSQL
#   docker-compose run --rm submit                 # submit configs/quickstart.yaml to them
#   MLflow UI http://127.0.0.1:5000, Dask dashboard http://127.0.0.1:8787
# Every published port is bound to 127.0.0.1 (reach it from elsewhere via an SSH tunnel).
# Neither the Dask scheduler nor MLflow authenticates anyone: whoever reaches the scheduler
# runs code on the workers, whoever reaches MLflow edits the records. Keep these ports on
# loopback or behind the site's access control; do not publish them on 0.0.0.0.
# Services reach each other by name (scheduler:8786, mlflow:5000); MLflow's --allowed-hosts
# lists those names. The sweep store lives in the `data` volume at /data, mounted at the same
# path in the workers and the client. tests/integration/test_compose_processes.py starts these services
# as plain processes on 127.0.0.1 from this file (service names and ports mapped to loopback
# ports, volumes to directories, "all interfaces" to 127.0.0.1; see tests/fixtures/compose_helpers.py),
# so every command here must run as written.

x-project-image: &project-image
  image: cascadesweep:latest
  build:
    context: .
    dockerfile: Dockerfile

services:
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: mlflow
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD (the MLflow database password)}
      POSTGRES_DB: mlflow
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U mlflow -d mlflow"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  mlflow:
    <<: *project-image
    environment:
      MLFLOW_SERVER_ENABLE_JOB_EXECUTION: "false"   # no GenAI job consumers: the project runs none
    command:
      - mlflow
      - server
      - --host
      - 0.0.0.0
      - --port
      - "5000"
      - --workers
      - "2"
      - --backend-store-uri
      - postgresql+psycopg://mlflow:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD (the MLflow database password)}@postgres:5432/mlflow
      - --artifacts-destination
      - /mlartifacts
      - --allowed-hosts
      - mlflow,mlflow:5000,localhost,localhost:5000,127.0.0.1,127.0.0.1:5000
    ports:
      - "127.0.0.1:5000:5000"
    volumes:
      - mlartifacts:/mlartifacts
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:5000/health')"]
      interval: 5s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  scheduler:
    <<: *project-image
    command:
      - dask
      - scheduler
      - --host
      - 0.0.0.0
      - --port
      - "8786"
      - --dashboard-address
      - ":8787"
    ports:
      - "127.0.0.1:8786:8786"
      - "127.0.0.1:8787:8787"
    restart: unless-stopped

  worker:
    <<: *project-image
    command:
      - dask
      - worker
      - tcp://scheduler:8786
      - --nthreads
      - "1"
      - --host
      - 0.0.0.0
      - --dashboard-address
      - ":0"
    volumes:
      - data:/data
    depends_on:
      - scheduler
    deploy:
      replicas: 2
    restart: unless-stopped

  submit:
    <<: *project-image
    profiles: ["submit"]
    command:
      - cascadesweep
      - submit
      - /configs/quickstart.yaml
      - --scheduler
      - tcp://scheduler:8786
      - --tracking-uri
      - http://mlflow:5000
      - --no-progress
    volumes:
      - data:/data
      - ./configs:/configs:ro
    depends_on:
      scheduler:
        condition: service_started
      mlflow:
        condition: service_healthy

volumes:
  data:
  pgdata:
  mlartifacts:
