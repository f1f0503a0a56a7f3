# One image for every synform process but the monitor; the command picks the role, e.g.
#   docker run --rm synform:0.1.0 agent --robot f1 --connect tcp/ROUTER_HOST:7447
# The monitor's image adds Rerun (the `monitor` extra). Build from the repository root:
#   docker build -f deploy/Dockerfile -t synform:0.1.0 .
#   docker build -f deploy/Dockerfile --target monitor -t synform-monitor:0.1.0 .
# BASE: any Debian-based image with python3 (>= 3.11) and its venv module. Every stage
# uses it, so the virtualenv copied out of the builder finds the same interpreter.
ARG BASE=python:3.11-slim

# --- builder: the compiler, the virtualenv, every bundled scenario's MPC solver ----------
FROM ${BASE} AS builder
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*
# pip trusts the base image's CA bundle (a base made locally carries the host's).
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PATH=/opt/venv/bin:$PATH \
    SYNFORM_CACHE_DIR=/opt/synform/solvers
RUN python3 -m venv /opt/venv
WORKDIR /src
COPY deploy/image_build.py /usr/local/lib/
# The dependencies get layers of their own, so an edit of the source reuses them.
COPY pyproject.toml ./
RUN python3 /usr/local/lib/image_build.py requirements pyproject.toml > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt
COPY README.md ./
COPY synform/ synform/
COPY agents/ agents/
COPY sim_world/ sim_world/
COPY network_emulator/ network_emulator/
COPY configs/ configs/
# From /, not /src: there, Python would import the source tree instead of the install.
# `--all` fails unless every bundled scenario that uses the MPC got a compiled solver.
RUN pip install --no-deps . && cd / && synform build-solver --all
# PLUGINS: pip requirements of your plugins (docs/plugins.md), e.g. a wheel or a project
# folder under deploy/plugins/ (the only folder of them the build context lets in), or a
# package name: `--build-arg PLUGINS=deploy/plugins/my_ctrl-1.0-py3-none-any.whl`.
ARG PLUGINS=""
COPY deploy/plugins/ deploy/plugins/
RUN if [ -n "$PLUGINS" ]; then pip install $PLUGINS; fi

# --- the virtualenvs to ship: no pip, one copy of each shared library --------------------
FROM builder AS venv
RUN pip uninstall -y -q pip setuptools \
    && python3 /usr/local/lib/image_build.py link-duplicates /opt/venv

FROM builder AS monitor-venv
RUN python3 /usr/local/lib/image_build.py requirements pyproject.toml monitor > /tmp/monitor.txt \
    && pip install -r /tmp/monitor.txt \
    && pip uninstall -y -q pip setuptools \
    && python3 /usr/local/lib/image_build.py link-duplicates /opt/venv

# --- runtime images: no compiler, no source, no build leftovers --------------------------
FROM ${BASE} AS runtime-base
# /runs receives the world's run folder (a named volume in deploy/compose.yaml).
RUN useradd --system --uid 10001 --create-home --home-dir /home/synform synform \
    && mkdir /runs && chown synform /runs
ENV PATH=/opt/venv/bin:$PATH \
    SYNFORM_CACHE_DIR=/opt/synform/solvers
USER synform
# The emulator is the Zenoh router: every other process connects to it on 7447/tcp.
EXPOSE 7447/tcp
ENTRYPOINT ["synform"]
CMD ["--help"]

FROM runtime-base AS monitor
COPY --from=monitor-venv /opt/venv /opt/venv

# The default target (last): every role but the monitor. The prebuilt solvers are only
# loaded (read-only, owned by root); without a compiler nothing else can be built here.
FROM runtime-base AS runtime
COPY --from=venv /opt/venv /opt/venv
COPY --from=builder /opt/synform/solvers /opt/synform/solvers
