#!/usr/bin/env bash
# Create .venv/ with Python >= 3.12 and install this project into it (editable, with dev tools and LIBERO).
# Looks for $PYTHON, then python3.12/3.13/python3 on PATH, then pyenv's installed versions.
set -euo pipefail
cd "$(dirname "$0")/.."

is_312() { "$1" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; }

find_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3.12 python3.13 python3; do
    if [ -n "$candidate" ] && command -v "$candidate" >/dev/null && is_312 "$(command -v "$candidate")"; then
      command -v "$candidate"; return 0
    fi
  done
  if command -v pyenv >/dev/null; then
    for candidate in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.(1[2-9])' | sort -V); do
      candidate="$(pyenv root)/versions/$candidate/bin/python"
      if [ -x "$candidate" ] && is_312 "$candidate"; then echo "$candidate"; return 0; fi
    done
  fi
  return 1
}

if [ ! -x .venv/bin/python ]; then
  python=$(find_python) || { echo "error: Python >= 3.12 not found (set PYTHON=/path/to/python3.12)" >&2; exit 1; }
  echo "creating .venv with $python"
  "$python" -m venv .venv
fi
# No wheel cache: PyPI's PyTorch and its CUDA libraries would keep several GB more on disk beside the venv.
.venv/bin/python -m pip install --quiet --no-cache-dir --upgrade pip
.venv/bin/python -m pip install --quiet --no-cache-dir -e ".[dev,libero]"

# LeRobot's video decoder (torchcodec) needs FFmpeg's shared libraries; without them every LeRobot
# command prints a long "Could not load libtorchcodec" traceback. Installed here where apt can.
if ! ldconfig -p 2>/dev/null | grep 'libavutil\.so' >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing FFmpeg's libraries (apt-get install ffmpeg)"
    apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null 2>&1 \
      || { apt-get update -qq && apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null; } \
      || echo "note: apt-get could not install FFmpeg; LeRobot will print a torchcodec traceback" >&2
  else
    echo "note: FFmpeg's libraries are missing (install FFmpeg, e.g. 'sudo apt-get install ffmpeg');" \
      "LeRobot then prints a torchcodec traceback at start-up" >&2
  fi
fi
touch .venv/.installed
