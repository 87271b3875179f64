#!/usr/bin/env bash
# What tests/test_socketcan_tier.py needs to boot a QEMU guest with a real vcan0 (this
# machine's kernel has no SocketCAN): Debian 12, as root; idempotent: does nothing once
# everything is there. Usage: .ci/install-vm.sh [VENV]  (default .venv; it must exist).
#   qemu-system-x86    qemu-system-x86_64, and /usr/lib/qemu/virtiofsd (tests/vm.py uses it)
#   linux-image-amd64  the guest kernel in /boot, with its vcan/can/virtiofs/9p modules
#   busybox-static     vng builds its initramfs around it
#   kmod, iproute2     modprobe vcan / ip link in the guest (the guest runs the host's /sbin)
#   virtme-ng          vng, into the venv
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
VENV=${1:-.venv}
VIRTME_NG=virtme-ng==1.42
PKGS=(qemu-system-x86 linux-image-amd64 busybox-static kmod iproute2)
die() { echo "install-vm.sh: $*" >&2; exit 1; }

missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  [ "$(id -u)" = 0 ] || die "${missing[*]} missing; run as root"
  apt-get install -y -q --no-install-recommends "${missing[@]}" \
    || { apt-get update -q && apt-get install -y -q --no-install-recommends "${missing[@]}"; } \
    || die "apt-get install ${missing[*]} failed"
fi

[ -x "$VENV/bin/python" ] || die "no venv at $VENV (create it first, e.g. make setup)"
if [ "$("$VENV/bin/python" -m pip show virtme-ng 2>/dev/null | sed -n 's/^Version: //p')" \
     != "${VIRTME_NG#*==}" ]; then
  "$VENV/bin/python" -m pip install --quiet "$VIRTME_NG" || die "pip install $VIRTME_NG failed"
fi

compgen -G "/boot/vmlinuz-*" >/dev/null || die "no /boot/vmlinuz-* after installing linux-image-amd64"
command -v qemu-system-x86_64 >/dev/null || die "qemu-system-x86_64 not on PATH"
PATH="$VENV/bin:$PATH" vng --version >/dev/null || die "$VENV/bin/vng does not run"
