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
trap 'kill "${pid:-}" "${rerun_pid:-}" "${join_pid:-}" 2>/dev/null || true; rm -rf "$root"' EXIT
# The address a `twill serve` writing to file $1 listens on, once it says
# (empty if it has not within 10 s).
listening_on() {
    for _ in $(seq 100); do
        grep -q "^twill listening on" "$1" 2>/dev/null && break
        sleep 0.1
    done
    sed -n 's/^twill listening on //p' "$1"
}
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
# SIGTERM (the Rerun service's STOPSIGNAL), then wait for the exit (at most
# 20 s: a process that ignores its stop signal is a failure).
stop_term() {
    kill -TERM "$1"
    for _ in $(seq 200); do
        kill -0 "$1" 2>/dev/null || { wait "$1" || true; return 0; }
        sleep 0.1
    done
    echo "ci-steps: pid $1 ignored SIGTERM" >&2
    kill -KILL "$1"
    exit 1
}

# The compose stack's Rerun service (docker/rerun.Dockerfile): its install
# and its command, on free loopback ports instead of 9876 and 9090. (It
# runs as this user: the wheel lives in this user's Python.)
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r tests/rerun/requirements.txt
rerun_cli="$(python3 -c 'import rerun, pathlib; print(pathlib.Path(rerun.__file__).parent.parent / "rerun_cli" / "rerun")')"
grpc_port="$(free_port)"
web_port="$(free_port)"
RERUN_ANALYTICS=0 "$rerun_cli" --serve-web --bind 127.0.0.1 --port "$grpc_port" --web-viewer-port "$web_port" --server-memory-limit 1GiB >"$root/rerun.log" 2>&1 &
rerun_pid=$!
# Its HEALTHCHECK.
for _ in $(seq 100); do
    python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$web_port/')" 2>/dev/null && break
    sleep 0.2
done
# (grep reads the whole page: `curl | grep -q` fails under pipefail when
# grep stops reading early.)
grep -q "Rerun" <<<"$(curl -fsS "http://127.0.0.1:$web_port/")" || { echo "ci-steps: the Rerun web viewer is not served" >&2; cat "$root/rerun.log" >&2; exit 1; }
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
# Mesa (the Vulkan loader looks for adapters even on the CPU image) wants a
# private runtime dir.
mkdir -m 0700 "$root/xdg"
[ -z "${run_as[*]}" ] || chown 10001:10001 "$root/xdg"
# The image listens on 0.0.0.0:7878; here a free loopback port.
env -i PATH=/usr/bin:/bin HOME="$root/var/lib/twill" XDG_RUNTIME_DIR="$root/xdg" \
    TWILL_ADDR=127.0.0.1:0 TWILL_WEB_ROOT="$root/usr/share/twill/web" TWILL_STATE_DIR="$root/var/lib/twill" TWILL_LOG=warn \
    TWILL_RERUN="connect:rerun+http://127.0.0.1:$grpc_port/proxy" \
    "${run_as[@]}" "$root/usr/local/bin/twill" serve >"$out" &
pid=$!
base="$(listening_on "$out")"
[ -n "$base" ] || { echo "ci-steps: the server did not start" >&2; exit 1; }
# HEALTHCHECK.
curl -fsS "$base/healthz" >/dev/null
# The viewer is inside.
grep -q "twill viewer" <<<"$(curl -fsS "$base/")"
curl -fsS "$base/app.js" >/dev/null
# compose: the demo session streams into the Rerun proxy. A viewer joining
# the proxy (as the web viewer does) receives it.
sleep 2
RERUN_ANALYTICS=0 "$rerun_cli" --save "$root/joined.rrd" --bind 127.0.0.1 --port "$(free_port)" "rerun+http://127.0.0.1:$grpc_port/proxy" >/dev/null 2>&1 &
join_pid=$!
sleep 3
stop_term "$join_pid"
join_pid=
frames="$(python3 tests/rerun/summarize_rrd.py "$root/joined.rrd" 2>/dev/null | python3 -c 'import json, sys; s = json.load(sys.stdin); print(s["entities"].get("/world/fabrics/1/weft", {}).get("rows", 0))')"
[ "$frames" -gt 0 ] || { echo "ci-steps: no twill frames reached the Rerun proxy" >&2; exit 1; }
# STOPSIGNAL SIGTERM: drains, saves, exits 0.
kill -TERM "$pid"
wait "$pid"
pid=
[ -s "$root/var/lib/twill/demo/snapshot.bin" ] || { echo "ci-steps: no saved session after SIGTERM" >&2; exit 1; }
# The Rerun service's STOPSIGNAL.
stop_term "$rerun_pid"
rerun_pid=

# The gpu target: the same binary with TWILL_BACKEND=gpu. Mesa's software
# Vulkan driver stands in for the NVIDIA runtime's: the server starts on it,
# says so, and its demo fabric steps on the GPU backend.
gpu_out="$root/gpu-stdout"
env -i PATH=/usr/bin:/bin HOME="$root/var/lib/twill" XDG_RUNTIME_DIR="$root/xdg" \
    TWILL_ADDR=127.0.0.1:0 TWILL_WEB_ROOT="$root/usr/share/twill/web" TWILL_LOG=info TWILL_BACKEND=gpu TWILL_DEMO_SIZE=32 \
    "${run_as[@]}" "$root/usr/local/bin/twill" serve >"$gpu_out" 2>&1 &
pid=$!
base="$(listening_on "$gpu_out")"
[ -n "$base" ] || { echo "ci-steps: the gpu variant did not start" >&2; cat "$gpu_out" >&2; exit 1; }
grep -q "solver backend: gpu on" "$gpu_out" || { echo "ci-steps: the gpu variant did not log its adapter" >&2; exit 1; }
for _ in $(seq 100); do
    metrics="$(curl -fsS "$base/metrics")"
    ticks="$(sed -n 's/^twill_ticks_total \([0-9]*\).*/\1/p' <<<"$metrics")"
    [ "${ticks:-0}" -gt 10 ] && break
    sleep 0.2
done
grep -q 'twill_backend_info{backend="gpu"' <<<"$metrics" || { echo "ci-steps: /metrics lacks the gpu backend" >&2; exit 1; }
[ "${ticks:-0}" -gt 0 ] || { echo "ci-steps: the gpu variant's session does not tick" >&2; grep ticks <<<"$metrics" >&2; cat "$gpu_out" >&2; exit 1; }
kill -TERM "$pid"
wait "$pid"
pid=
echo "ci-steps: image steps ran: built, served as uid ${run_as:+10001}$( [ -z "${run_as[*]}" ] && id -u ), healthy, streamed $frames frames to the Rerun proxy, drained; gpu target ran $ticks ticks on $(grep -o 'gpu on [^(]*' "$gpu_out" | head -1 | sed 's/^gpu on //')"
