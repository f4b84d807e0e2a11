# The DP console and simulator in one image: the FastAPI app (port 8000) and the viser 3D view (8080).
#   docker build -t dpconsole .
#   docker run --rm -p 8000:8000 -p 8080:8080 dpconsole      # then open http://127.0.0.1:8000/
# The 3D view's URL (GET /api/viser) names the container's viser port, so publish it on the same number.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PORT=8000 \
    VISER_PORT=8080

# Node and npm from Debian, only to install web/'s pinned browser libraries (web/package-lock.json).
RUN apt-get update \
 && apt-get install -y --no-install-recommends nodejs npm \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --create-home --uid 10001 --shell /usr/sbin/nologin dp

WORKDIR /app

# Python dependencies first (their own layer): the exact pins of pyproject.toml, no test extras.
COPY pyproject.toml ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
      > /tmp/requirements.txt \
 && pip install -r /tmp/requirements.txt \
 && rm /tmp/requirements.txt

# The console's npm dependencies, when it has any (served from web/node_modules, no CDN).
COPY web ./web
RUN if [ -f web/package.json ]; then \
      cd web && npm ci --omit=dev --no-audit --no-fund --loglevel=error && npm cache clean --force; \
    fi

# The code runs from /app (sim/config.py finds config/ next to sim/; server/ serves web/ from here).
COPY config ./config
COPY sim ./sim
COPY server ./server
# the plant's numba kernels compiled into their cache beside the code (read by user dp at run time)
RUN python -m sim.warm

USER dp
EXPOSE 8000 8080
HEALTHCHECK --interval=15s --timeout=3s --start-period=30s --retries=3 \
  CMD python -c "import os, sys, urllib.request; r = urllib.request.urlopen(f'http://127.0.0.1:{os.environ[\"PORT\"]}/api/health', timeout=2); sys.exit(0 if r.status == 200 else 1)"

# python is PID 1 and gets SIGTERM from `docker stop` (graceful shutdown of the sessions). The ports come
# from PORT and VISER_PORT above, which server/settings.py reads (docker run -e PORT=9000 ... to change them).
CMD ["python", "-m", "server", "--host", "0.0.0.0"]
