# ersim job server image: the API (`ersim serve`) and workers (`ersim worker`) from one image.
# Build from the repository root:  docker build -f docker/Dockerfile -t ersim .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    ERSIM_DATA_DIR=/data \
    ERSIM_CACHE_DIR=/data/cache \
    NUMBA_CACHE_DIR=/data/cache/numba

WORKDIR /app
COPY pyproject.toml README.md ./
COPY ersim ersim
COPY server server
COPY worker worker
COPY migrations migrations
# Installed in place (editable; a wheel install carries the migrations package as well). psycopg is the
# PostgreSQL driver of the shared-queue deployment (docker/compose.postgres.yaml).
RUN pip install --upgrade pip && pip install -e . "psycopg[binary]>=3.2" \
    && useradd --create-home --uid 1000 ersim && mkdir -p /data/results && chown -R ersim:ersim /data
USER ersim
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"
CMD ["ersim", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
