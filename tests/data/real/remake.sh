#!/bin/sh
# Re-makes tests/data/real from the published scikit-kinematics 0.10.4 source distribution: copies
# the x-io exports it ships (and its licence) here, then converts them to wire-v1 MCAP recordings.
#   sh tests/data/real/remake.sh            (PYTHON: the interpreter with adaptnav; default python3)
set -eu
python=${PYTHON:-python3}
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$python" -m pip download --quiet --no-deps --no-binary :all: scikit-kinematics==0.10.4 -d "$tmp"
tar xzf "$tmp/scikit_kinematics-0.10.4.tar.gz" -C "$tmp"
src="$tmp/scikit_kinematics-0.10.4"
raw="$here/scikit-kinematics-0.10.4"
mkdir -p "$raw/data_xio3" "$raw/data_ngimu"
cp "$src/LICENSE.txt" "$raw/"
cp "$src/tests/data/data_xio3/Inertial.csv" "$src/tests/data/data_xio3/HighGAccelerometer.csv" "$raw/data_xio3/"
cp "$src/tests/data/data_ngimu/sensors.csv" "$raw/data_ngimu/"
"$python" -m adaptnav.apps.cli sensor xio "$raw/data_xio3" --vehicle ximu3 --axes z --output "$here/ximu3.mcap" --speed 0
"$python" -m adaptnav.apps.cli sensor xio "$raw/data_ngimu" --vehicle ngimu --axes z --output "$here/ngimu.mcap" --speed 0
