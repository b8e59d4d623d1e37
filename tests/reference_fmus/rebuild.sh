#!/usr/bin/env bash
# Rebuild the Modelica Reference FMUs kept here as test data (FMI 2.0 and 3.0, linux64),
# with their reference results and license, from modelica/Reference-FMUs at COMMIT.
#
#   bash tests/reference_fmus/rebuild.sh [CHECKOUT]
#
# CHECKOUT: a clone of https://github.com/modelica/Reference-FMUs (cloned into a temporary
# folder when not given). Needs git, gcc and CMake >= 3.17 (Debian's /usr/bin/cmake is
# preferred to a pip-installed one). The default build type is kept: the Release flags make
# gcc 12 see a -Werror=stringop-truncation in Resource/model.c.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
COMMIT="$(sed -n 's/^commit: //p' "$HERE/SOURCE.md")"
MODELS_2="BouncingBall Dahlquist Feedthrough Resource Stair VanDerPol"
MODELS_3="$MODELS_2 Clocks Roberts StateSpace"  # the last three: refused, with a reason
CMAKE="$(command -v /usr/bin/cmake || command -v cmake)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
SRC="${1:-}"
if [ -z "$SRC" ]; then
  git clone --quiet https://github.com/modelica/Reference-FMUs "$WORK/src"
  SRC="$WORK/src"
fi
git -C "$SRC" checkout --quiet "$COMMIT"
for v in 2 3; do
  "$CMAKE" -S "$SRC" -B "$WORK/build$v" -DFMI_VERSION=$v >/dev/null
  "$CMAKE" --build "$WORK/build$v" -j2 >/dev/null
  models="MODELS_$v"
  mkdir -p "$HERE/$v.0"
  for m in ${!models}; do
    cp "$WORK/build$v/fmus/$m.fmu" "$HERE/$v.0/$m.fmu"
  done
done
mkdir -p "$HERE/expected"
for m in $MODELS_3; do
  for f in "$SRC/$m/${m}_out.csv" "$SRC/$m/${m}_in.csv"; do
    if [ -f "$f" ]; then cp "$f" "$HERE/expected/"; fi
  done
done
cp "$SRC/LICENSE.txt" "$HERE/LICENSE.txt"
echo "rebuilt from $COMMIT into $HERE"
