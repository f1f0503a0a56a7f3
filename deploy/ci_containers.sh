#!/usr/bin/env bash
# The container deployment, run for real with podman (docs/deployment.md):
#  1. podman & co (installed with apt-get when missing), a local Debian base image;
#  2. the images from deploy/Dockerfile; a fresh container loads every prebuilt solver
#     with no compiler in the image;
#  3. the generated compose deployment of `default` to a settled formation (the world's
#     exit code and its metrics), torn down (containers, volume, network);
#  4. the same, secured: each service mounts only its own credentials, and a container
#     holding f1's credentials cannot publish as any other robot;
#  5. the emulator and the robots on two podman networks, as on two hosts: every robot
#     runs through and every link delivers (the settle time is reported).
# Run as root (from any folder). Env: SYNFORM (the CLI; default .venv/bin/synform),
# BASE_IMAGE (a base to use instead of the one made here with mmdebstrap).
# With CI=true a missing runtime is a failure, as everywhere else: nothing is skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
SYNFORM=${SYNFORM:-.venv/bin/synform}
PY=$(dirname "$SYNFORM")/python
VERSION=$("$SYNFORM" --version | awk '{print $NF}')
IMAGE=synform:$VERSION
MONITOR_IMAGE=synform-monitor:$VERSION
PROJECT=synform-ci
WORK=$(mktemp -d "${TMPDIR:-/tmp}/synform-containers.XXXXXX")
START=$SECONDS

say() { printf 'ci_containers [%3ds] %s\n' $((SECONDS - START)) "$*"; }
die() { say "FAILED: $*" >&2; exit 1; }

# --- 1. the runtime ---------------------------------------------------------------------
PACKAGES=(podman runc netavark aardvark-dns containernetworking-plugins fuse-overlayfs
          slirp4netns uidmap podman-compose mmdebstrap)
missing=()
for tool in podman runc podman-compose mmdebstrap; do
    command -v "$tool" >/dev/null || missing+=("$tool")
done
if ((${#missing[@]})); then
    [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null \
        || die "missing ${missing[*]}; install: apt-get install ${PACKAGES[*]}"
    say "installing ${PACKAGES[*]} (missing: ${missing[*]})"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${PACKAGES[@]}" >/dev/null
fi
# runc (crun refuses this kind of machine's cgroup layout) and ulimits that a container
# may set (without them every start fails with `setrlimit ... Operation not permitted`).
CONF=/etc/containers/containers.conf
if [[ ! -e $CONF ]]; then
    say "writing $CONF (runtime runc, default ulimits)"
    mkdir -p "$(dirname "$CONF")"
    cat >"$CONF" <<'CONF'
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
CONF
else
    say "keeping $CONF as it is"
fi
say "$(podman --version), $(podman-compose --version 2>/dev/null | grep -i composer)"

# --- 2. the images ------------------------------------------------------------------------
# No image registry is reachable here, so the base is made from Debian's packages: the
# host's apt sources (an older snapshot: hence Check-Valid-Until), without docs, and with
# the host's extra CA certificates, which pip inside the build then trusts as the host's
# does. Its tag carries a hash of this recipe, so a changed recipe makes a new base.
make_base() {  # make_base TAG
    mmdebstrap --quiet --variant=minbase --include=python3,python3-venv,ca-certificates \
        --aptopt='Acquire::Check-Valid-Until "false"' \
        --dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-exclude=/usr/share/man/*' \
        --dpkgopt='path-exclude=/usr/share/locale/*' \
        --customize-hook='cp /usr/local/share/ca-certificates/*.crt "$1/usr/local/share/ca-certificates/" 2>/dev/null || true' \
        --customize-hook='chroot "$1" update-ca-certificates >/dev/null' \
        --customize-hook='rm -rf "$1"/var/lib/apt/lists/* "$1"/var/cache/apt/*' \
        bookworm "$WORK/rootfs.tar"
    podman import --quiet "$WORK/rootfs.tar" "$1" >/dev/null
    rm -f "$WORK/rootfs.tar"
}
LOCAL_BASE=localhost/synform-base:bookworm-$(declare -f make_base | sha256sum | cut -c1-12)
BASE_IMAGE=${BASE_IMAGE:-$LOCAL_BASE}
t=$SECONDS
if [[ $BASE_IMAGE != "$LOCAL_BASE" ]]; then
    say "base image: $BASE_IMAGE (from BASE_IMAGE)"
elif podman image exists "$LOCAL_BASE"; then
    say "base image: reusing $LOCAL_BASE, made $(podman image inspect -f '{{.Created}}' "$LOCAL_BASE") (podman rmi it to remake it)"
else
    say "base image: making $LOCAL_BASE with mmdebstrap"
    make_base "$LOCAL_BASE"
    say "base image: made in $((SECONDS - t)) s, $(podman image inspect -f '{{.Size}}' "$LOCAL_BASE" | awk '{printf "%.0f MB", $1/1e6}')"
fi
build() {  # build TAG [podman build options]
    local tag=$1
    shift
    podman build --quiet --build-arg "BASE=$BASE_IMAGE" --ignorefile deploy/Dockerfile.dockerignore \
        -f deploy/Dockerfile -t "$tag" "$@" . >"$WORK/build-${tag%%:*}.log" 2>&1 \
        || { tail -40 "$WORK/build-${tag%%:*}.log" >&2; die "podman build of $tag"; }
}
t=$SECONDS
build "$IMAGE"
build "$MONITOR_IMAGE" --target monitor
say "images built in $((SECONDS - t)) s (layers cached by podman): $IMAGE $(podman image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}'), $MONITOR_IMAGE $(podman image inspect -f '{{.Size}}' "$MONITOR_IMAGE" | awk '{printf "%.0f MB", $1/1e6}')"

# A fresh container, no network, read-only: no compiler exists in it, and every bundled
# scenario's solver loads from the cache baked in at build time (--all fails otherwise).
podman run --rm --network none --read-only --entrypoint sh "$IMAGE" -c \
    '! command -v gcc cc >/dev/null' || die "a C compiler is in the runtime image"
podman run --rm --network none --read-only "$IMAGE" build-solver --all >"$WORK/solvers.log" 2>&1 \
    || { cat "$WORK/solvers.log" >&2; die "a fresh container would have to compile a solver"; }
say "fresh container: every prebuilt solver loads, nothing compiled ($(grep -c 'compiled' "$WORK/solvers.log") scenarios)"

# --- 3.-5. runs -------------------------------------------------------------------------
ROBOTS=$("$PY" -c 'from synform.scenario.loading import load_scenario
print(*load_scenario("configs/default.toml").robots)')
N_ROBOTS=$(wc -w <<<"$ROBOTS")
PROJECTS=()
NETWORKS=()
CONTAINERS=()
teardown() {
    local p
    for p in "${PROJECTS[@]}"; do
        podman-compose -p "$p" -f "$WORK/$p.yaml" down -v >/dev/null 2>&1 || true
        podman network rm -f "${p}_fleet" >/dev/null 2>&1 || true  # podman-compose 1.0.3 keeps it
    done
    ((${#CONTAINERS[@]})) && podman rm -f "${CONTAINERS[@]}" >/dev/null 2>&1
    ((${#NETWORKS[@]})) && podman network rm -f "${NETWORKS[@]}" >/dev/null 2>&1
    return 0
}
trap 'teardown; rm -rf "$WORK"' EXIT

check_gone() {  # nothing of a project is left: containers, volumes, network
    local left
    left=$(podman ps -aq --filter "label=io.podman.compose.project=$1"
           podman volume ls -q --filter "label=io.podman.compose.project=$1"
           podman network ls -q --filter "name=^$1")
    [[ -z $left ]] || die "$1 left behind: $left"
}

settled() {  # settled RUN_FOLDER: every follower settled, per the world's metrics
    "$PY" - "$1/metrics.json" <<'PY'
import json
import sys

m = json.load(open(sys.argv[1]))
followers = {r: v for r, v in m["robots"].items() if v["leader"] is not None}
unsettled = sorted(r for r, v in followers.items() if v["settle_time_s"] is None)
if not followers or unsettled or not m["all_settled"]:
    sys.exit(f"the formation did not settle: {unsettled or 'no followers'}")
print(f"formation settled at {m['formation_settle_time_s']:.1f} s, all {len(followers)} followers")
PY
}

connected() {  # connected RUN_FOLDER: every robot ticked all run long, every link delivered
    "$PY" - "$1/metrics.json" <<'PY'
import json
import sys

m = json.load(open(sys.argv[1]))
want = 0.5 * m["duration_s"] / m["period_s"]  # connected, not necessarily on time
short = sorted(r for r, v in m["robots"].items() if v["ticks"] < want)
silent = sorted(k for k, v in m["links"].items() if v["delivered"] == 0)
if short or silent or not m["links"]:
    sys.exit(f"robots that missed ticks: {short}; links that delivered nothing: {silent}")
ticks = min(v["ticks"] for v in m["robots"].values())
print(f"every robot ticked (at least {ticks} times), all {len(m['links'])} links delivered")
PY
}

compose_run() {  # compose_run PROJECT [deploy compose options]: up to the world's exit
    local p=$1 t=$SECONDS
    shift
    "$SYNFORM" deploy compose configs/default.toml "$@" --out "$WORK/$p.yaml" >/dev/null
    PROJECTS+=("$p")
    podman-compose -p "$p" -f "$WORK/$p.yaml" up --no-build \
        --abort-on-container-exit --exit-code-from world >"$WORK/$p.log" 2>&1 &
    UP_PID=$!
    UP_PROJECT=$p
    UP_T=$t
}

compose_wait() {  # the world's exit code, its metrics and every agent's solver
    local p=$UP_PROJECT rc=0 msg
    wait "$UP_PID" || rc=$?
    [[ $rc == 0 ]] || { tail -40 "$WORK/$p.log" >&2; die "$p: the world exited $rc"; }
    podman cp "${p}_world_1:/runs/default" "$WORK/$p-run" || die "$p: no run folder"
    msg=$(settled "$WORK/$p-run" 2>&1) || die "$p: $msg"
    say "$p: $msg (compose up to the world's exit: $((SECONDS - UP_T)) s)"
    # Every agent loaded the image's compiled solver (the build prebuilt it; no compiler).
    ! grep "MPC solver .*interpreted" "$WORK/$p.log" >&2 || die "$p: an agent runs interpreted"
    [[ $(grep -c "MPC solver .* compiled (/opt/synform/solvers/" "$WORK/$p.log") == "$N_ROBOTS" ]] \
        || die "$p: not every agent reported its prebuilt solver"
}

compose_down() {  # containers, volume and network gone
    local p=$UP_PROJECT t=$SECONDS
    podman-compose -p "$p" -f "$WORK/$p.yaml" down -v >/dev/null 2>&1
    podman network rm "${p}_fleet" >/dev/null
    check_gone "$p"
    say "$p: torn down in $((SECONDS - t)) s: no container, volume or network left"
}

# 3. open
compose_run "$PROJECT-open"
compose_wait
compose_down

# 4. secured: fresh credentials, handed to the image's user (uid 10001)
"$SYNFORM" deploy secrets configs/default.toml --out "$WORK/secrets" >/dev/null
chown -R 10001:10001 "$WORK/secrets"
compose_run "$PROJECT-secure" --secrets "$WORK/secrets"
compose_wait
# Then, on the same router container (podman-compose 1.0.3 leaves it running; `start`
# makes sure): f1's credentials, as a compromised robot's container would hold them, try
# to put as every other robot, while the monitor's credentials (which may read
# everything) watch. Nothing may arrive. Done after the run, so the probe's load does not
# disturb the formation's timing.
podman start "$PROJECT-secure_emulator_1" >/dev/null
SEC=/run/synform/secrets
podman run --rm --network "$PROJECT-secure_fleet" \
    -v "$WORK/secrets/agent/f1.json:$SEC/agent/f1.json:ro" \
    -v "$WORK/secrets/monitor.json:$SEC/monitor.json:ro" \
    "$IMAGE" deploy check-acl --robot f1 --connect tcp/emulator:7447 --fleet demo \
    --secrets "$SEC" >"$WORK/acl.log" 2>&1 \
    || { cat "$WORK/acl.log" >&2; die "f1's credentials could publish as another robot"; }
say "secured: $(tail -1 "$WORK/acl.log")"
compose_down

# 5. two hosts: the router host runs the emulator in a container and publishes its port;
# the robots' host runs the world and the agents in containers on a network of its own,
# connecting out to the router host's address (here: this machine's address on the
# robots' network, which exists while a container runs on it).
ROUTER_NET=$PROJECT-router-host
ROBOT_NET=$PROJECT-robot-host
podman network create "$ROUTER_NET" >/dev/null && NETWORKS+=("$ROUTER_NET")
podman network create "$ROBOT_NET" >/dev/null && NETWORKS+=("$ROBOT_NET")
ROUTER_HOST=$(podman network inspect -f '{{range .Subnets}}{{.Gateway}}{{end}}' "$ROBOT_NET")
PORT=$("$PY" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
ENDPOINT=tcp/$ROUTER_HOST:$PORT
t=$SECONDS
CONTAINERS+=("$PROJECT-world" "$PROJECT-emulator")
podman run -d --name "$PROJECT-world" --network "$ROBOT_NET" "$IMAGE" \
    world --connect "$ENDPOINT" --fleet demo --out /runs/default >/dev/null
podman run -d --name "$PROJECT-emulator" --network "$ROUTER_NET" -p "$ROUTER_HOST:$PORT:7447" \
    -v "$PWD/configs/default.toml:/etc/synform/default.toml:ro" "$IMAGE" \
    emulator --scenario /etc/synform/default.toml --listen tcp/0.0.0.0:7447 >/dev/null
for robot in $ROBOTS; do
    CONTAINERS+=("$PROJECT-agent-$robot")
    podman run -d --name "$PROJECT-agent-$robot" --network "$ROBOT_NET" "$IMAGE" \
        agent --robot "$robot" --connect "$ENDPOINT" --fleet demo >/dev/null
done
rc=$(podman wait "$PROJECT-world")
[[ $rc == 0 ]] || { podman logs "$PROJECT-world" 2>&1 | tail -30 >&2; die "two hosts: the world exited $rc"; }
podman cp "$PROJECT-world:/runs/default" "$WORK/two-hosts-run"
# What this run shows is the network path (the compose runs above show the settling):
# every robot ticked through the run and every link delivered, across the two networks.
msg=$(connected "$WORK/two-hosts-run" 2>&1) || die "two hosts: $msg"
settle=$(settled "$WORK/two-hosts-run" 2>&1) || true
msg="$msg; $settle"
say "two hosts (router on $ROUTER_NET, robots on $ROBOT_NET via $ENDPOINT): $msg ($((SECONDS - t)) s)"
podman rm -f "${CONTAINERS[@]}" >/dev/null
podman network rm "${NETWORKS[@]}" >/dev/null
CONTAINERS=()
NETWORKS=()
say "done in $((SECONDS - START)) s"
