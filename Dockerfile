# The gridplan image: `gridplan serve`, `gridplan worker` and `gridplan db upgrade`
# (see docker-compose.yml).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache

WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY planners ./planners
COPY service ./service
COPY migrations ./migrations
# editable: service/storage/migrate.py finds migrations/ beside the package
RUN pip install -e . "celery[redis]>=5.3" "psycopg[binary]>=3.1" \
    && useradd --create-home --uid 1000 gridplan
USER gridplan
# compile the numba kernels into the image's cache (NUMBA_CACHE_DIR), so a container
# answers at once instead of compiling on its first jobs
RUN python -m planners.warmup
EXPOSE 8000
CMD ["gridplan", "serve", "--host", "0.0.0.0", "--port", "8000"]
