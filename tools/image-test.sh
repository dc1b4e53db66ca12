#!/usr/bin/env bash
# make image: build the container image with podman and run it (not part of make test: it needs podman, a
# network to the package registries and several minutes).
#
#   1. podman, runc and mmdebstrap from Debian's packages, if missing (as root, with apt-get);
#   2. the base image localhost/fgs-bookworm-base: Debian 12 made with mmdebstrap (python3 3.11, venv, dev
#      headers, make, git, build-essential, cmake, CA certificates), once: it is kept in podman's store;
#   3. podman build of the Dockerfile on that base (BASE build argument), timed: the default route of the
#      Dockerfile, the README's set-up (pinned PyPI wheels, make setup);
#   4. in the container: make demo DEMO_DURATION_S=30 (the run folders mounted from the host: study.json
#      must come out), then a short test selection ($FGS_IMAGE_TESTS);
#   5. the figures: image size, build time, the demo's time and its table.
#
# The containers run with --network none: DDS on the container's own loopback, apart from any graph of the host.
# Environment: FGS_IMAGE (tag, default localhost/fgs:latest), FGS_IMAGE_BASE (default localhost/fgs-bookworm-base),
# FGS_IMAGE_WORK (default /tmp/fgs-image: the base's tarball, the logs, the demo's run folders),
# FGS_IMAGE_TESTS (pytest arguments inside the container).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
IMAGE="${FGS_IMAGE:-localhost/fgs:latest}"
BASE="${FGS_IMAGE_BASE:-localhost/fgs-bookworm-base:latest}"
WORK="${FGS_IMAGE_WORK:-/tmp/fgs-image}"
TESTS="${FGS_IMAGE_TESTS:-tests/test_cdr.py tests/test_ament_layout.py tests/msgs tests/graph/test_graph_foxglove.py}"
say() { printf '[image] %s\n' "$*"; }

mkdir -p "$WORK"
# --- 1. the tools
need=()
command -v podman >/dev/null || need+=(podman)
command -v runc >/dev/null || need+=(runc)
command -v mmdebstrap >/dev/null || need+=(mmdebstrap)
if [ ${#need[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        say "installing ${need[*]} (apt-get)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq podman runc mmdebstrap uidmap slirp4netns fuse-overlayfs >/dev/null
    else
        echo "image-test: need ${need[*]}: apt-get install podman runc mmdebstrap uidmap slirp4netns fuse-overlayfs" >&2
        exit 1
    fi
fi
# crun (podman's default) refuses hybrid cgroups here and runc cannot set podman's default rlimits: a
# configuration of this script's own (the system's is not touched)
printf '[containers]\ndefault_ulimits = []\n' > "$WORK/containers.conf"
export CONTAINERS_CONF="$WORK/containers.conf"
PODMAN=(podman --runtime runc)

# --- 2. the base
if ! "${PODMAN[@]}" image exists "$BASE"; then
    say "making the base $BASE with mmdebstrap (Debian 12, minbase)"
    t0=$SECONDS
    rm -f "$WORK/bookworm.tar"
    mmdebstrap --quiet --variant=minbase \
        --include=python3,python3-venv,python3-dev,make,git,build-essential,cmake,ca-certificates \
        bookworm "$WORK/bookworm.tar"
    "${PODMAN[@]}" import "$WORK/bookworm.tar" "$BASE" >/dev/null
    rm -f "$WORK/bookworm.tar"
    say "base made in $((SECONDS - t0)) s"
fi

# --- 3. the build (this machine reaches the package index through its own CA bundle: mounted into the build)
certs=()
if [ -f /etc/ssl/certs/ca-certificates.crt ]; then
    certs=(-v /etc/ssl/certs:/etc/ssl/certs:ro --env PIP_CERT=/etc/ssl/certs/ca-certificates.crt)
fi
say "podman build -t $IMAGE --build-arg BASE=$BASE $ROOT (log: $WORK/build.log)"
t0=$(date +%s.%N)
"${PODMAN[@]}" build --network host "${certs[@]}" --build-arg BASE="$BASE" -t "$IMAGE" "$ROOT" > "$WORK/build.log" 2>&1 \
    || { tail -40 "$WORK/build.log" >&2; echo "image-test: the build failed ($WORK/build.log)" >&2; exit 1; }
build_s=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.0f}')" "$t0" "$(date +%s.%N)")
size=$("${PODMAN[@]}" image inspect --format '{{.Size}}' "$IMAGE")
size_gb=$(python3 -c "import sys; print(f'{int(sys.argv[1]) / 1e9:.2f}')" "$size")
say "built in $build_s s; image $size_gb GB"

# --- 4. the demo and the tests, inside
rm -rf "$WORK/runs"; mkdir -p "$WORK/runs"
say "podman run $IMAGE make demo DEMO_DURATION_S=30 (log: $WORK/demo.log)"
t0=$SECONDS
"${PODMAN[@]}" run --rm --network none -v "$WORK/runs:/opt/fgs/runs" "$IMAGE" make demo DEMO_DURATION_S=30 \
    > "$WORK/demo.log" 2>&1 || { tail -40 "$WORK/demo.log" >&2; echo "image-test: make demo failed in the container" >&2; exit 1; }
demo_s=$((SECONDS - t0))
python3 - "$WORK/runs/demo/study.json" <<'EOF'
import json, math, sys
r = json.load(open(sys.argv[1]))   # fgs study --json: the table by FSM projection and geometry
rows = [(p, g, d) for p, gs in r['by_projection'].items() for g, d in gs.items()]
assert rows and all(math.isfinite(d[k]) and d[k] > 0 for _, _, d in rows for k in ('single', 'multi')), r
print(f"[image] study.json: {len(rows)} rows ({', '.join(f'{g} {p}' for p, g, _ in rows)}), {r['duration_s']:g} s runs")
EOF
say "podman run $IMAGE pytest $TESTS (log: $WORK/tests.log)"
t0=$SECONDS
"${PODMAN[@]}" run --rm --network none "$IMAGE" bash -c ". ros2_ws/env.sh && python -m pytest -q -p no:cacheprovider $TESTS" \
    > "$WORK/tests.log" 2>&1 || { tail -40 "$WORK/tests.log" >&2; echo "image-test: the tests failed in the container" >&2; exit 1; }
tests_s=$((SECONDS - t0))

# --- 5. the figures
echo
echo "image $IMAGE on $BASE: $size_gb GB, built in $build_s s"
echo "make demo DEMO_DURATION_S=30 in the container: $demo_s s; its table:"
sed -n '/^Roll-leakage study/,/study (SuperBIT row)/p' "$WORK/demo.log" | sed 's/^/  /'
echo "tests in the container ($tests_s s): $(tail -1 "$WORK/tests.log")"
