#!/usr/bin/env bash
# Creates, once, the Python environment of scripts/play_gymnasium.py and of the
# interop tests (Gymnasium, numpy, safetensors, onnx, ONNX Runtime, TensorBoard at the
# versions pinned in scripts/requirements-interop.txt; no torch), and prints its python:
#
#   export ZCDQN_PYTHON=$(scripts/python_env.sh)
#
# The venv is ${ZCDQN_VENV:-${XDG_CACHE_HOME:-~/.cache}/zc-dqn/venv-<hash of the pins>}:
# later calls with the same pins reuse it (a changed pin makes a new one). Needs python3
# with venv (Debian: apt-get install python3 python3-venv) and the package index.
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
  "") ;;
  *) echo "python_env.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
esac
req=scripts/requirements-interop.txt
hash=$(sha256sum "$req" | cut -c1-12)
venv=${ZCDQN_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/zc-dqn/venv-$hash}
imports="import gymnasium, numpy, safetensors, onnx, onnxruntime, tensorboard"
if ! { [[ -x "$venv/bin/python" ]] && "$venv/bin/python" -c "$imports" 2>/dev/null; }; then
  command -v python3 >/dev/null ||
    { echo "python_env.sh: python3 not found (Debian: apt-get install python3 python3-venv)" >&2; exit 2; }
  echo "python_env.sh: creating $venv (once)" >&2
  rm -rf "$venv.tmp"
  mkdir -p "$(dirname "$venv")"
  python3 -m venv "$venv.tmp" >&2 ||
    { echo "python_env.sh: python3 -m venv failed (Debian: apt-get install python3-venv)" >&2; exit 2; }
  "$venv.tmp/bin/python" -m pip install -q --disable-pip-version-check -r "$req" >&2
  rm -rf "$venv"
  mv "$venv.tmp" "$venv"
  "$venv/bin/python" -c "$imports"
fi
echo "$venv/bin/python"
