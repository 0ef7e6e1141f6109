FROM python:3.11-slim
WORKDIR /app
COPY . /app
RUN pip install --no-cache-dir . && paintfarm bench --size 8x8 --spp 1 --workers 1 >/dev/null
ENV PAINTFARM_CACHE_DIR=/root/.cache/paintfarm/kernels
