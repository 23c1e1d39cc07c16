#!/usr/bin/env bash
# The Dockerfile's build and run steps, run outside a container (no Docker
# engine runs on CI machines): the same commands, as a non-root user with
# the image's uid, environment, health check and stop signal. A step that
# would break the image breaks here. Called by scripts/test.
set -euo pipefail
cd "$(dirname "$0")/.."

# Stage "web".
npm ci --prefix clients/web --no-audit --no-fund --loglevel=error
npm run --prefix clients/web --silent build >/dev/null
# Stage "server".
cargo build --release --locked -p twill-server --bin twill

# Runtime: the image's layout under a temporary root.
root="$(mktemp -d)"
trap 'kill "${pid:-}" 2>/dev/null || true; rm -rf "$root"' EXIT
install -D -m 0755 "${CARGO_TARGET_DIR:-target}/release/twill" "$root/usr/local/bin/twill"
mkdir -p "$root/usr/share/twill/web" "$root/var/lib/twill"
cp -r clients/web/dist/. "$root/usr/share/twill/web/"

# USER 10001: as root (CI), drop to that uid like the image does.
run_as=()
if [ "$(id -u)" = 0 ]; then
    chown -R 10001:10001 "$root/var/lib/twill"
    chmod 0755 "$root"
    run_as=(setpriv --reuid=10001 --regid=10001 --clear-groups)
fi
out="$root/stdout"
# The image listens on 0.0.0.0:7878; here a free loopback port.
env -i PATH=/usr/bin:/bin HOME="$root/var/lib/twill" \
    TWILL_ADDR=127.0.0.1:0 TWILL_WEB_ROOT="$root/usr/share/twill/web" TWILL_STATE_DIR="$root/var/lib/twill" TWILL_LOG=warn \
    "${run_as[@]}" "$root/usr/local/bin/twill" serve >"$out" &
pid=$!
for _ in $(seq 100); do
    grep -q "^twill listening on" "$out" 2>/dev/null && break
    sleep 0.1
done
base="$(sed -n 's/^twill listening on //p' "$out")"
[ -n "$base" ] || { echo "ci-steps: the server did not start" >&2; exit 1; }
# HEALTHCHECK.
curl -fsS "$base/healthz" >/dev/null
# The viewer is inside.
curl -fsS "$base/" | grep -q "twill viewer"
curl -fsS "$base/app.js" >/dev/null
# STOPSIGNAL SIGTERM: drains, saves, exits 0.
kill -TERM "$pid"
wait "$pid"
pid=
[ -s "$root/var/lib/twill/demo/snapshot.bin" ] || { echo "ci-steps: no saved session after SIGTERM" >&2; exit 1; }
echo "ci-steps: image steps ran: built, served as uid ${run_as:+10001}$( [ -z "${run_as[*]}" ] && id -u ), healthy, drained"
