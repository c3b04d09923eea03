# hydrofdi server: the live dashboard and the analysis API on port 8000.
#   docker build -t hydrofdi .
#   docker run -p 8000:8000 -e HYDROFDI_API_TOKEN=<token> -v hydrofdi-data:/data hydrofdi
# It listens on 0.0.0.0: without HYDROFDI_API_TOKEN it refuses to start
# (HYDROFDI_ALLOW_OPEN=1 runs it open on purpose). docker compose: see .env.example.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    HYDROFDI_DATA_DIR=/data \
    HYDROFDI_SCENARIO_DIR=/app/recordings/scenarios \
    HYDROFDI_WEB_DIR=/app/web

WORKDIR /app
# README.m[d]: copied when present (pyproject.toml names it as the readme).
COPY pyproject.toml README.m[d] ./
COPY server ./server
COPY recordings ./recordings
COPY web ./web
# Editable, so the package finds recordings/ and web/ beside it (numba caches its
# kernels under ~/.cache/hydrofdi/numba, keyed by their sources); byte-compiled, since
# PYTHONDONTWRITEBYTECODE would otherwise have Python compile the sources at every start.
RUN pip install -e . \
    && python -m compileall -q server/hydrofdi \
    && python -c "import hydrofdi.api.app"

VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"
CMD ["hydrofdi", "serve", "--host", "0.0.0.0", "--port", "8000"]
