#!/usr/bin/env bash
# Install the Debian packages aidnav needs, only those that are missing.
set -euo pipefail
pkgs=(build-essential libeigen3-dev gcc-arm-none-eabi libnewlib-arm-none-eabi
      valgrind libglib2.0-0 libglib2.0-dev libinih-dev libcmocka-dev
      python3-venv iproute2 util-linux
      clang libclang-rt-dev    # make fuzz: clang 14 + libFuzzer (libclang_rt.fuzzer)
      can-utils locales        # test-canserial: asc2log reads our ASC dumps (de_DE built by the test)
      openjdk-17-jdk-headless  # make lcm-java / lcm-spy: javac, jar, javap (lcm.jar comes with the lcm wheel)
      gdal-bin                 # ogrinfo reads the GeoJSON export (tests/python/test_exports.py)
      libccd-dev               # aidnav-verify: libccd (double precision), MPR narrow phase
      qemu-system-arm)         # make test-m7 / bench-m7: the core on an emulated Cortex-M7 (mps2-an500)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then exit 0; fi
echo "deps: installing ${missing[*]}"
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
