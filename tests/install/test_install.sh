#!/usr/bin/env bash
# The installed program: `cmake --install` into a fresh prefix, then `vgl serve` started from
# another folder serves the web UI (/) and the presets; `cpack -G DEB` gives a package that
# declares its runtime dependencies. Usage: test_install.sh BUILD_DIR
set -euo pipefail
build="$(cd "$1" && pwd)"
work="$(mktemp -d)"
server_pid=""
cleanup() { [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT
fail() { echo "FAILED: $*" >&2; [ -f "$work/serve.log" ] && cat "$work/serve.log" >&2; exit 1; }

cmake --install "$build" --prefix "$work/prefix" >/dev/null
[ -x "$work/prefix/bin/vgl" ] || fail "no bin/vgl under the prefix"
[ -f "$work/prefix/share/vgl/presets/quick.json" ] || fail "presets not installed"
[ -f "$work/prefix/share/vgl/web/index.html" ] || fail "web UI not installed"

# From a folder that has neither presets/ nor web/, with no environment pointing at them.
mkdir "$work/elsewhere"
cd "$work/elsewhere"
env -u VGL_PRESETS_DIR -u VGL_WEB_ROOT "$work/prefix/bin/vgl" serve --port 0 --db "$work/vgl.sqlite" \
  2>"$work/serve.log" &
server_pid=$!
port=""
for _ in $(seq 1 100); do  # up to 10 s for the "listening" line
  port="$(sed -n 's#.*listening on http://127.0.0.1:\([0-9]*\).*#\1#p' "$work/serve.log")"
  [ -n "$port" ] && break
  kill -0 "$server_pid" 2>/dev/null || fail "vgl serve exited"
  sleep 0.1
done
[ -n "$port" ] || fail "vgl serve did not report its port"

status="$(curl -s -o "$work/index.html" -w '%{http_code}' "http://127.0.0.1:$port/")"
[ "$status" = 200 ] || fail "/ answered $status"
grep -qi "<html" "$work/index.html" || fail "/ is not the web UI"
status="$(curl -s -o "$work/presets.json" -w '%{http_code}' "http://127.0.0.1:$port/api/presets")"
[ "$status" = 200 ] || fail "/api/presets answered $status"
grep -q '"quick"' "$work/presets.json" || fail "/api/presets does not list the quick preset"
kill "$server_pid"; wait "$server_pid" 2>/dev/null || true; server_pid=""

# The Debian package and its declared dependencies.
mkdir "$work/pkg"
cd "$work/pkg"
cpack -G DEB --config "$build/CPackConfig.cmake" >/dev/null
deb="$(ls "$work"/pkg/vgl_*.deb)"
info="$(dpkg-deb -I "$deb")"
grep -q '^ Depends:.*libsqlite3-0' <<<"$info" || fail "the package does not declare libsqlite3-0: $info"
files="$(dpkg-deb -c "$deb")"
grep -q './usr/bin/vgl$' <<<"$files" || fail "the package has no /usr/bin/vgl"
grep -q './usr/share/vgl/web/index.html$' <<<"$files" || fail "the package has no web UI"
echo "install: prefix serves / and /api/presets from another folder; $(basename "$deb"):$(grep '^ Depends:' <<<"$info")"
echo "1 passed, 0 failed"
