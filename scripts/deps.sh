#!/usr/bin/env bash
# Installs the Debian packages edbench needs, or, when not root, prints the
# exact apt-get line and fails. Called by every Makefile target that builds.
set -euo pipefail
PKGS=(cmake make gcc g++ pkg-config
      libsuitesparse-dev liblbfgs-dev coinor-libipopt-dev libgsl-dev libjansson-dev
      libopenblas-dev libgmsh-dev tetgen libcgal-demo gnuplot-nox
      libopenmpi-dev openmpi-bin python3 time)
missing=()
for p in "${PKGS[@]}"; do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [[ "$st" == "install ok installed" ]] || missing+=("$p")
done
[[ ${#missing[@]} -eq 0 ]] && exit 0
line="apt-get install -y ${missing[*]}"
if [[ $(id -u) -ne 0 ]]; then
    echo "edbench: missing Debian packages; run as root:" >&2
    echo "  $line" >&2
    exit 1
fi
echo "edbench: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -q >&2
apt-get install -y -q "${missing[@]}" >&2
