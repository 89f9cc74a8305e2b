# A reproducible CPU image of hypo-bench.
#   docker build -f docker/Dockerfile -t hypo-bench .
#   docker run --rm hypo-bench python -m hypo_bench.run --domain uav
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libegl1 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/hypo-bench
# torch first, so the project's torch range is already satisfied. For a CPU-only wheel, point
# pip at a CPU wheel index: docker build --build-arg PIP_EXTRA_INDEX_URL=<index> ...
ARG PIP_EXTRA_INDEX_URL=""
RUN pip install --no-cache-dir torch==2.13.0
COPY pyproject.toml README.md ./
COPY hypo_bench ./hypo_bench
COPY domains ./domains
COPY agents ./agents
RUN pip install --no-cache-dir -e ".[all]"
COPY tests ./tests
CMD ["python", "-m", "hypo_bench.run", "--list"]
