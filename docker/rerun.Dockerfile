# The Rerun web viewer of the compose stack: the `rerun` CLI from the
# rerun-sdk wheel (the same version as the server's `rerun` crate) hosting
# the web viewer on 9090 and the gRPC proxy on 9876 that twill streams into.
# Build from the repository root, run with an init (the CLI must not be
# PID 1, which ignores signals it has no handler for):
#   docker build -f docker/rerun.Dockerfile -t twill-rerun .
#   docker run --init --rm -p 127.0.0.1:9090:9090 -p 127.0.0.1:9876:9876 twill-rerun
# The same install and command run in CI outside a container
# (docker/ci-steps.sh).
FROM python:3.11-slim-bookworm
COPY tests/rerun/requirements.txt /tmp/rerun-requirements.txt
# The CLI binary itself, not the Python wrapper: a stop signal reaches it.
RUN pip install --no-cache-dir -r /tmp/rerun-requirements.txt \
    && ln -s "$(python3 -c 'import rerun, pathlib; print(pathlib.Path(rerun.__file__).parent.parent / "rerun_cli" / "rerun")')" /usr/local/bin/rerun-cli \
    && useradd --system --uid 10002 --create-home rerun
ENV RERUN_ANALYTICS=0
USER 10002
EXPOSE 9090 9876
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 CMD ["python3", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:9090/')"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["rerun-cli", "--serve-web", "--bind", "0.0.0.0", "--port", "9876", "--web-viewer-port", "9090", "--server-memory-limit", "1GiB"]
