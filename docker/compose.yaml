# A local stack: the twill server with its viewer, sessions saved in a named
# volume, the port bound to localhost only.
#   docker compose -f docker/compose.yaml up --build
# then open the browser URL the server prints (docker compose logs twill).
# The Rerun web viewer joins this file with the Rerun issue: the server
# cannot stream to Rerun yet.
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
    volumes:
      - twill-state:/var/lib/twill
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
volumes:
  twill-state: {}
