#!/usr/bin/env bash
# Installs the built tree into a temporary prefix, builds a separate consumer project against it
# with find_package(kinetrace), and runs it.
set -euo pipefail
build_dir=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
test -x "$work/prefix/bin/kinetrace"
test -f "$work/prefix/include/kinetrace/core/marker_trajectories.h"
cmake -S "$source_dir/tests/install/consumer" -B "$work/consumer" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$work/prefix" --log-level=WARNING > "$work/configure.log"
cmake --build "$work/consumer" > "$work/build.log"
"$work/consumer/consumer" "$work/out.trc"
"$work/prefix/bin/kinetrace" --version
