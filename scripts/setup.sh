#!/usr/bin/env bash
# One-time, idempotent set-up of a fresh machine for vgrasp.
#
# Installs:
#   - Debian packages: mesa-vulkan-drivers + libvulkan1 (llvmpipe Vulkan for the wgpu renderer on
#     CPU-only machines) and iproute2 (`ip netns`: the Ray tests' loopback-only namespace);
#     skipped when already present.
#   - A Python environment in `.venv/` with torch==2.13.0 (the libtorch that tch 0.26 links
#     against) and mediapipe==0.10.21 (the `vgrasp pose` sidecar; its hand models ship in the wheel),
#     and the Python package's tooling and test dependencies (maturin, gymnasium,
#     stable-baselines3, pytest; onnx and onnxruntime for the policy export and its test, with
#     onnx 1.22 and protobuf 4.25: mediapipe 0.10.21 needs protobuf < 5, which onnx 1.23 refuses).
#   - The `vgrasp` Python package (crates/vg-py), built with maturin and installed into `.venv/`.
#
# Stamp files record what was installed and from which sources, so a second run takes about a
# second.
# Usage: scripts/setup.sh            (from anywhere inside the repository)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

TORCH_VERSION="2.13.0"
MEDIAPIPE_VERSION="0.10.21"
VENV="$root/.venv"
STAMP="$VENV/.vgrasp-setup-v1"
PY_TOOLS="maturin==1.16.0 gymnasium==1.4.0 stable-baselines3==2.9.2 pytest==9.2.0 onnx==1.22.0 onnxruntime==1.31.1 protobuf==4.25.9"
WANT="torch==$TORCH_VERSION mediapipe==$MEDIAPIPE_VERSION $PY_TOOLS"

log() { printf '[setup] %s\n' "$*" >&2; }

# --- Debian packages -------------------------------------------------------------------------
need_apt=()
for pkg in mesa-vulkan-drivers libvulkan1 iproute2; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        need_apt+=("$pkg")
    fi
done
if [ "${#need_apt[@]}" -gt 0 ]; then
    log "installing Debian packages: ${need_apt[*]}"
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

# --- Python environment ----------------------------------------------------------------------
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] && [ -x "$VENV/bin/python" ]; then
    log "python environment up to date ($WANT)"
else
    if [ ! -x "$VENV/bin/python" ]; then
        log "creating $VENV"
        python3 -m venv "$VENV"
    fi
    log "installing $WANT into $VENV (first time: a few minutes, about 5 GB)"
    # shellcheck disable=SC2086
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "torch==$TORCH_VERSION" "mediapipe==$MEDIAPIPE_VERSION" $PY_TOOLS
    echo "$WANT" >"$STAMP"
fi

# tch's build script (torch-sys) finds libtorch through this interpreter.
"$VENV/bin/python" -c "import torch, mediapipe; print(f'[setup] torch {torch.__version__}, mediapipe {mediapipe.__version__}')" >&2

# A stable path to the pip torch folder (it has include/ and lib/, the layout libtorch has), so
# that .cargo/config.toml can point torch-sys (LIBTORCH) and the binaries' rpath at it without
# knowing the Python version.
# The link is relative, so it survives moving the checkout.
torch_dir="$("$VENV/bin/python" -c "import os, sys, torch; print(os.path.relpath(os.path.dirname(torch.__file__), sys.argv[1]))" "$VENV")"
if [ "$(readlink "$VENV/libtorch" 2>/dev/null || true)" != "$torch_dir" ]; then
    log "linking $VENV/libtorch -> $torch_dir"
    ln -sfn "$torch_dir" "$VENV/libtorch"
fi

# --- the vgrasp Python package ---------------------------------------------------------------
# Rebuilt when a source it is made of changed: the crate itself, the crates it links (vg-train,
# without its learner, among them), the vendored rapier, the bundled assets they embed, the lock
# file.
py_sources="$(find crates/vg-py crates/vg-train crates/vg-recon crates/vg-viz crates/vg-cmaes crates/vg-env crates/vg-mesh crates/vg-hand crates/vg-filter vendor/rapier3d \
    assets/config assets/reference assets/policy Cargo.lock -type f \( -name '*.rs' -o -name '*.py' -o -name '*.toml' \
    -o -name '*.json' -o -name '*.lock' -o -name '*.patch' -o -name '*.wgsl' \) -not -path '*/tests/*' | LC_ALL=C sort \
    | xargs sha256sum | sha256sum | cut -d' ' -f1)"
PY_STAMP="$VENV/.vgrasp-python-package"
if [ -f "$PY_STAMP" ] && [ "$(cat "$PY_STAMP")" = "$py_sources" ] \
    && "$VENV/bin/python" -c "import vgrasp" 2>/dev/null; then
    log "vgrasp Python package up to date"
else
    log "building the vgrasp Python package (crates/vg-py) into $VENV"
    rm -rf target/wheels
    "$VENV/bin/maturin" build --quiet --release -m crates/vg-py/Cargo.toml -o target/wheels \
        -i "$VENV/bin/python" >&2
    "$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps --force-reinstall \
        target/wheels/vgrasp-*.whl
    echo "$py_sources" >"$PY_STAMP"
fi

# --- Ray and RLlib (and the MuJoCo anchor's mujoco), beside .venv ----------------------------
# RLlib 2.60 pins gymnasium 1.2.2 and needs numpy 2; mediapipe 0.10.21 (the pose step) needs
# numpy < 2. So Ray gets its own environment, `.venv-ray`, whose own packages (ray[rllib],
# gymnasium 1.2.2, numpy 2, pandas, ...) come first and which reads torch and the vgrasp package
# from .venv's site-packages through a .pth file (appended to the path, so behind its own).
# mujoco 4.0.1 (numpy 2 too) is there for examples/python/bench_vec.py's MuJoCo anchor.
RAY_VENV="$root/.venv-ray"
RAY_WANT="ray[rllib]==2.60.0 gymnasium==1.2.2 mujoco==4.0.1"
RAY_STAMP="$RAY_VENV/.vgrasp-ray-v1"
site_packages="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
if [ -f "$RAY_STAMP" ] && [ "$(cat "$RAY_STAMP")" = "$RAY_WANT $site_packages" ] && [ -x "$RAY_VENV/bin/python" ]; then
    log "ray environment up to date ($RAY_WANT)"
else
    [ -x "$RAY_VENV/bin/python" ] || python3 -m venv "$RAY_VENV"
    ray_site="$("$RAY_VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    echo "$site_packages" >"$ray_site/zz-vgrasp-venv.pth"
    log "installing $RAY_WANT into $RAY_VENV"
    # pip sees .venv's mediapipe through the .pth and warns that it wants numpy < 2: it is never
    # imported here, so that warning is dropped
    # shellcheck disable=SC2086
    "$RAY_VENV/bin/pip" install --quiet --disable-pip-version-check $RAY_WANT \
        2> >(grep -v -e "mediapipe" -e "dependency resolver" >&2)
    "$RAY_VENV/bin/python" -c "import ray, ray.rllib, torch, vgrasp" \
        || { log "the ray environment cannot import ray, torch and vgrasp"; exit 1; }
    echo "$RAY_WANT $site_packages" >"$RAY_STAMP"
fi
