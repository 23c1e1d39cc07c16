# A local stack: the twill server with its browser viewer, and the Rerun web
# viewer that every session streams into; sessions saved in a named volume,
# ports bound to localhost only.
#   docker compose -f docker/compose.yaml up --build
# then open
#   the twill viewer: the browser URL the server prints (docker compose logs twill)
#   Rerun:            http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy
# (the Rerun web viewer runs in your browser and reads the gRPC proxy on
# 9876 directly, so both ports are published).
name: twill
services:
  twill:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: twill:latest
    ports:
      - "127.0.0.1:7878:7878"
    environment:
      TWILL_PUBLIC_URL: "http://127.0.0.1:7878"
      # Fixed demo tokens, so the URLs survive restarts; change them.
      TWILL_EDITOR_TOKEN: "change-me-editor"
      TWILL_VIEWER_TOKEN: "change-me-viewer"
      # Every session streams to the Rerun proxy (and reconnects if it restarts).
      TWILL_RERUN: "connect:rerun+http://rerun:9876/proxy"
      # A dedicated server: ticks under SCHED_FIFO (see ulimits below).
      TWILL_TICK_PRIORITY: "realtime"
    volumes:
      - twill-state:/var/lib/twill
    # Lets the (non-root) server put its tick threads under SCHED_FIFO at
    # priority 10 (TWILL_TICK_PRIORITY above); without it they run at
    # normal priority and the log says so.
    ulimits:
      rtprio: 10
    depends_on:
      rerun:
        condition: service_healthy
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
  rerun:
    build:
      context: ..
      dockerfile: docker/rerun.Dockerfile
    image: twill-rerun:latest
    # An init as PID 1 hands the stop signal to the CLI.
    init: true
    ports:
      - "127.0.0.1:9090:9090"
      - "127.0.0.1:9876:9876"
    stop_signal: SIGTERM
    restart: unless-stopped
volumes:
  twill-state: {}
