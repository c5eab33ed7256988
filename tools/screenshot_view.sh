#!/bin/sh
# tools/screenshot_view.sh: make docs/view.png, the README's screenshot of the Rerun view of
# the bundled fixture flight (`datas view fixtures/flight9-demo.mcap`). Not part of `make test`.
#
# Installs (Debian, as root, only if one is missing; otherwise it says what to install):
#   xvfb                  a virtual X display (no screen needed)
#   mesa-vulkan-drivers   lavapipe, Vulkan on the CPU (no GPU needed), and libvulkan1
#   libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6 libx11-xcb1   what the viewer's window loads
# and the project's venv (`make venv`) if there is none.
#
# Runs:
#   .venv/bin/python -m datas.view.screenshot --out docs/view.png [ARGS...]
# which starts Xvfb (-nolisten tcp), starts the Rerun viewer of rerun-sdk as `datas view` spawns
# it (gRPC on 127.0.0.1, a free port) with --window-size 1600x1040 --renderer vulkan, sends it the
# flight as `datas view FLIGHT --connect URL` does, puts the time cursor 93 % through the flight,
# takes a screenshot through rerun.experimental.ViewerClient, crops off the viewer's top bar and
# writes a 256-colour PNG. ARGS: see `.venv/bin/python -m datas.view.screenshot --help`
# (--size, --at, --flight, --top-bar, --headless). Takes about half a minute.
set -eu
cd "$(dirname "$0")/.."

PACKAGES="xvfb mesa-vulkan-drivers libvulkan1 libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6 libx11-xcb1"
missing=""
for p in $PACKAGES; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing:$missing"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
  else
    echo "screenshot_view.sh needs the Debian packages:$missing" >&2
    exit 1
  fi
fi
test -x .venv/bin/python || make venv

exec .venv/bin/python -m datas.view.screenshot --out docs/view.png "$@"
