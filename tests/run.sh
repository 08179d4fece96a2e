#!/usr/bin/env bash
# Runs springbead's tests, first installing what they need when it is missing:
# lavapipe (a software Vulkan GPU) and Xvfb, for the GPU, renderer and window tests, the
# X11 libraries winit loads at run time (keyboard, cursor, input, screens), and Mesa's
# OpenGL through EGL (libEGL.so.1 from glvnd, Mesa's EGL vendor library, and the llvmpipe
# DRI driver: what wgpu's GL backend loads headless) for a second pass of the renderer
# tests on GL.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(mesa-vulkan-drivers libvulkan1 xvfb libxkbcommon-x11-0 libx11-xcb1 libxcursor1 libxi6 libxrandr2
  libegl1 libegl-mesa0 libgl1-mesa-dri)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "tests/run.sh: installing ${missing[*]}" >&2
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# Silences wgpu/Mesa noise on machines without a session runtime folder.
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR="$(mktemp -d)"
  chmod 0700 "$XDG_RUNTIME_DIR"
fi

cargo test --release "$@"

# The renderers again on wgpu's GL backend (llvmpipe through EGL), against the same
# references: GL lacks view formats and layered 3D storage writes, so it takes other paths
# (see tests/render.rs, which also checks that the frames really were drawn on GL).
# Only for the whole suite (arguments pick tests of the first pass alone).
if [ $# -eq 0 ]; then
  echo "tests/run.sh: the renderer tests again on GL (WGPU_BACKEND=gl)" >&2
  WGPU_BACKEND=gl cargo test --release --test render
  WGPU_BACKEND=gl cargo test --release --test surface snapshot_of_the_offline_egg
  WGPU_BACKEND=gl cargo test --release --test viewer the_window_under_xvfb
fi
