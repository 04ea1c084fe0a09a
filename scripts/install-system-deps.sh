#!/usr/bin/env bash
# Install the Debian packages the project needs when the machine lacks them:
#   libusb-1.0-0                 Open3D imports it
#   libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgomp1
#                                MuJoCo's headless renderer (EGL on Mesa's CPU driver), OpenCV
#   g++                          torch.compile of the training steps on a CPU (train.compile)
# and with --test, for the test suite only:
#   chromium                     the labeller's report is tested in a headless browser
#   slurmctld slurmd slurm-client munge
#                                a one-node SLURM cluster for --cluster slurm (5 s to install here)
# Idempotent: does nothing when every library is already present.
set -euo pipefail

with_test_tools=false
case "${1:-}" in
  "") ;;
  --test) with_test_tools=true ;;
  *) echo "usage: $0 [--test]   (--test: also what the test suite needs)" >&2; exit 2 ;;
esac

need=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib "libusb-1.0.so.0" || need+=(libusb-1.0-0)
command -v g++ >/dev/null 2>&1 || need+=(g++)
have_lib "libEGL.so.1" || need+=(libegl1)
have_lib "libGL.so.1" || need+=(libgl1)
have_lib "libgomp.so.1" || need+=(libgomp1)
have_lib "libEGL_mesa.so.0" || need+=(libegl-mesa0)
ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 || ls /usr/lib/*/dri/kms_swrast_dri.so >/dev/null 2>&1 || need+=(libgl1-mesa-dri)
if $with_test_tools; then
  command -v chromium >/dev/null 2>&1 || need+=(chromium)
  have_sbin() { command -v "$1" >/dev/null 2>&1 || [ -x "/usr/sbin/$1" ]; }
  have_sbin slurmctld || need+=(slurmctld)
  have_sbin slurmd || need+=(slurmd)
  have_sbin munged || need+=(munge)
  command -v sbatch >/dev/null 2>&1 || need+=(slurm-client)
fi

if [ ${#need[@]} -eq 0 ]; then
  exit 0
fi
echo "installing system packages: ${need[*]}"
if [ "$(id -u)" -eq 0 ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
elif command -v sudo >/dev/null; then
  sudo apt-get update -qq
  sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
else
  echo "error: missing system packages ${need[*]}; install them with apt-get as root" >&2
  exit 1
fi
