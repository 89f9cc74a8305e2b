# A reproducible CPU image of hypo-bench. Build from the repository root (its .dockerignore applies):
#   docker build -f docker/Dockerfile -t hypo-bench .
#   docker run --rm hypo-bench                      # the main job: HYPO on the UAV domain
#   docker run --rm hypo-bench python -m pytest -q  # the tests
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl PIP_NO_CACHE_DIR=1
# git: runs record the project's commit; libgl1/libegl1: MuJoCo's offscreen rendering. Debian's
# package versions are not pinned: the base image's security updates replace them; what shapes the
# numbers (MuJoCo, JSBSim, torch) is pinned by pip.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends git libgl1 libegl1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/hypo-bench
# The README's install, in its order: torch 2.13.0 first, here from PyTorch's CPU wheel index (PyPI's
# Linux wheel is the multi-GB CUDA build), then the project with every extra.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
COPY pyproject.toml README.md ./
COPY hypo_bench ./hypo_bench
COPY domains ./domains
COPY agents ./agents
COPY tests ./tests
RUN pip install -e ".[all]" \
    && useradd --create-home --uid 1000 runner \
    && chown -R 1000 /opt/hypo-bench
USER 1000
CMD ["python", "-m", "hypo_bench.run", "--domain", "uav"]
