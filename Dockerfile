# The image of every docker-compose service: the project itself (scheduler, workers, MLflow,
# the submitting client), so workers import exactly the client's cascadesweep.
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    MPLBACKEND=Agg

WORKDIR /opt/cascadesweep
COPY pyproject.toml README.md ./
COPY cascadesweep ./cascadesweep
# psycopg2: MLflow's PostgreSQL backend store (server only; harmless elsewhere)
RUN pip install ".[slurm]" "psycopg2-binary>=2.9" \
    && useradd --create-home --uid 1000 sweep \
    && mkdir -p /data /mlartifacts /configs \
    && chown sweep:sweep /data /mlartifacts

USER sweep
WORKDIR /data
CMD ["cascadesweep", "--help"]
