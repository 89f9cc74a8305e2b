#!/usr/bin/env bash
# Install the real Google Research Football engine (gfootball 2.10.2) for the football domain's
# `env.backend=grf`, into the active virtual environment:
#
#   . .venv/bin/activate && docker/install-grf.sh
#
# 1. the Debian packages the C++ engine builds against (installed with apt-get when run as root;
#    otherwise the script names the missing ones and stops);
# 2. gfootball's build prerequisites and gym 0.25.2 (gym 0.26 changed reset/step, which gfootball's
#    wrappers do not follow);
# 3. gfootball 2.10.2 from its source distribution, built without build isolation (its build script
#    calls a bare `python3` that must see the venv's psutil), so the venv's bin goes first on PATH;
# 4. the project's `grf` extra (editable, as the README installs the project).
#
# The engine build takes about 6 minutes on 2 cores; gfootball picks its own make parallelism
# (min(cores, free RAM / 0.5 GB)); GRF_JOBS=N caps it. Nothing is written outside the venv and a
# temporary folder. Debian 12 package names; on another distribution install the equivalents first
# (GRF_SKIP_APT=1 skips the check).
set -euo pipefail

GRF_VERSION=2.10.2
GYM_VERSION=0.25.2
APT_PACKAGES=(build-essential cmake libgl1-mesa-dev libsdl2-dev libsdl2-image-dev libsdl2-ttf-dev
              libsdl2-gfx-dev libboost-python-dev libboost-thread-dev libboost-system-dev
              libboost-filesystem-dev libboost-regex-dev libdirectfb-dev)
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

if [[ -z "${VIRTUAL_ENV:-}" ]]; then
    echo "install-grf.sh: activate the project's virtual environment first (. .venv/bin/activate)" >&2
    exit 2
fi
# gfootball's build script runs `python3 -c 'import psutil'`: the venv's interpreter must come first.
export PATH="$VIRTUAL_ENV/bin:$PATH"

# --- 1. system packages
if [[ "${GRF_SKIP_APT:-0}" != 1 ]]; then
    if ! command -v dpkg-query >/dev/null; then
        echo "install-grf.sh: no dpkg here; install the equivalents of: ${APT_PACKAGES[*]}," \
             "then rerun with GRF_SKIP_APT=1" >&2
        exit 2
    fi
    missing=()
    for pkg in "${APT_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
    done
    if (( ${#missing[@]} )); then
        if [[ "$(id -u)" != 0 ]]; then
            echo "install-grf.sh: missing system packages; as root run:" \
                 "apt-get update && apt-get install -y ${missing[*]}" >&2
            exit 2
        fi
        apt-get update
        apt-get install -y --no-install-recommends "${missing[@]}"
    fi
fi

# --- 2. build prerequisites and the gym gfootball speaks
python -m pip install psutil wheel setuptools six "gym==$GYM_VERSION"

# --- 3. gfootball from its source distribution
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python -m pip download --no-deps --no-binary :all: "gfootball==$GRF_VERSION" -d "$work"
tar -xzf "$work/gfootball-$GRF_VERSION.tar.gz" -C "$work"
src="$work/gfootball-$GRF_VERSION"
if [[ -n "${GRF_JOBS:-}" ]]; then  # a shared machine: cap the engine's make -j
    sed -i "s/make -j \$PARALLELISM/make -j ${GRF_JOBS}/" "$src/gfootball/build_game_engine.sh"
fi
python -m pip install --no-build-isolation "$src"

# --- 4. the project's grf extra (gym and gfootball are now satisfied; pip only checks the pins)
python -m pip install -e "$REPO[grf]"
python -c "import gfootball.env, gym; print('gfootball', '$GRF_VERSION', 'with gym', gym.__version__, 'is installed')"
