#!/usr/bin/env bash
# Installs the Debian packages TraqPoint-C++ needs (idempotent) and selects OpenBLAS.
set -euo pipefail

PKGS=(
  build-essential cmake ninja-build pkg-config git
  libtorch-dev libopencv-dev libeigen3-dev
  libopenblas0-openmp libopenblas-openmp-dev
  libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
  libhdf5-dev libzip-dev zlib1g-dev libsqlite3-dev
  libgloo-dev
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  pybind11-dev python3-dev python3-numpy
  colmap
  lomiri-wallpapers-16.04 mate-backgrounds
)
# `install-deps.sh --photos` also installs every package of real photographs the scene
# generator knows (KnownPhotoSources, docs/texture-sources.md): 372 photos instead of 27,
# about 220 MB to download. The shipped model's stage 1 (session 7 on) was trained with them.
# It also installs python3-opencv, which scripts/rig-pose-pairs.py (scripts/validate-stage1.sh)
# and the diagnostics in models/*/*.py use.
PHOTO_PKGS=(
  python3-opencv
  lomiri-wallpapers-20.04 plasma-workspace-wallpapers lxqt-themes tuxpaint-data tuxtype-data
  palapeli-data scribus-template sddm-theme-maldives endless-sky-data
)
if [ "${1:-}" = "--photos" ]; then PKGS+=("${PHOTO_PKGS[@]}"); fi

missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

if [ ${#missing[@]} -gt 0 ]; then
  echo "[install-deps] installing: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "[install-deps] all packages present"
fi

# libtorch links the system libblas; the reference BLAS makes conv/matmul 10x slower.
arch=$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)
for lib in libblas.so.3 liblapack.so.3; do
  cand=$(update-alternatives --list "${lib}-${arch}" 2>/dev/null | grep openblas | grep openmp | head -n1 || true)
  [ -n "$cand" ] || cand=$(update-alternatives --list "${lib}-${arch}" 2>/dev/null | grep openblas | head -n1 || true)
  if [ -n "$cand" ]; then
    cur=$(readlink -f "/etc/alternatives/${lib}-${arch}" 2>/dev/null || true)
    if [ "$cur" != "$(readlink -f "$cand")" ]; then
      $SUDO update-alternatives --set "${lib}-${arch}" "$cand" >/dev/null
      echo "[install-deps] selected $cand for $lib"
    fi
  fi
done
