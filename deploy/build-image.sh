#!/usr/bin/env bash
# Builds the image soaprl:<git short sha> (and soaprl:latest) without a registry: a rootfs
# tarball of our two release binaries, exactly the shared libraries `ldd` lists for them (and
# for /bin/sh, which runs the entrypoint), the dynamic loader, /etc/passwd with the non-root
# user soaprl (uid 10001), /tmp, and the run dir /var/lib/soaprl — then `docker import`.
#
# Idempotent: the tarball is reproducible (sorted, fixed mtimes and owners), its sha256 is the
# image's label soaprl.rootfs, and an image with the same label is tagged again, not rebuilt.
#
#   deploy/build-image.sh            uses target/release/{learner,actor}; builds them if missing
#   SOAPRL_BUILD=1 deploy/build-image.sh   runs `cargo build --release --workspace --bins` first
#   SOAPRL_IMAGE=name deploy/build-image.sh   another repository name (default soaprl)
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
image=${SOAPRL_IMAGE:-soaprl}
bin_dir=$root/target/release

die() { echo "build-image: $*" >&2; exit 1; }

command -v docker >/dev/null 2>&1 || die "docker is not installed (need the Docker Engine client and daemon)"
docker info >/dev/null 2>&1 || die "docker is installed but the daemon is not reachable (is dockerd running? permission on /var/run/docker.sock?)"
command -v ldd >/dev/null 2>&1 || die "ldd is missing (Debian package libc-bin)"

if [ "${SOAPRL_BUILD:-0}" = 1 ] || [ ! -x "$bin_dir/learner" ] || [ ! -x "$bin_dir/actor" ]; then
    echo "build-image: cargo build --release --workspace --bins" >&2
    (cd "$root" && "${CARGO:-cargo}" build --release --workspace --bins)
fi

tag=$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo dev)
work=$(mktemp -d /tmp/soaprl-image.XXXXXX)
trap 'rm -rf "$work"' EXIT
fs=$work/rootfs
mkdir -p "$fs"/{usr/local/bin,etc,tmp,var/lib/soaprl/run,proc,sys,dev,bin}

install -m 0755 "$bin_dir/learner" "$bin_dir/actor" "$fs/usr/local/bin/"
install -m 0755 "$root/deploy/entrypoint.sh" "$fs/usr/local/bin/soaprl-entrypoint"
sh_path=$(readlink -f /bin/sh)
install -m 0755 "$sh_path" "$fs/bin/sh"

# Every library ldd resolves ("name => /path (addr)") and the loader ("/lib64/ld-... (addr)"),
# copied (symlinks followed) to the path ldd printed, so the loader finds them where it looked.
libs=$(for b in "$fs/usr/local/bin/learner" "$fs/usr/local/bin/actor" "$fs/bin/sh"; do
    ldd "$b" | awk '$2 == "=>" && $3 ~ /^\// { print $3 } $1 ~ /^\// { print $1 }'
done | sort -u)
[ -n "$libs" ] || die "ldd listed no libraries: are the binaries dynamically linked for this host?"
# The libraries go to one directory on LD_LIBRARY_PATH (searched before the binaries' RUNPATH,
# which names this build's paths: under /tmp they would sit below the containers' /tmp tmpfs);
# the loader stays at the absolute path the binaries name as their interpreter.
libdir=/usr/local/lib/soaprl
mkdir -p "$fs$libdir"
for lib in $libs; do
    case "$lib" in
    */ld-linux*)
        mkdir -p "$fs$(dirname "$lib")"
        cp -L "$lib" "$fs$lib"
        ;;
    *) cp -L "$lib" "$fs$libdir/$(basename "$lib")" ;;
    esac
done
# MuJoCo builds (make mujoco-setup; ldd then lists libmujoco) also need the models: the
# gymnasium MJCF assets go to /usr/local/share/soaprl/mujoco-assets (SOAP_MUJOCO_ASSETS).
assets_env=
if echo "$libs" | grep -q libmujoco; then
    assets=${SOAP_MUJOCO_ASSETS:-$root/.build/mujoco/assets}
    [ -d "$assets" ] || die "the binaries link libmujoco but $assets is missing (make mujoco-setup, or set SOAP_MUJOCO_ASSETS)"
    mkdir -p "$fs/usr/local/share/soaprl/mujoco-assets"
    cp -rL "$assets/." "$fs/usr/local/share/soaprl/mujoco-assets/"
    assets_env=" SOAP_MUJOCO_ASSETS=/usr/local/share/soaprl/mujoco-assets"
fi
# Debian's loader path /lib64/ld-linux-x86-64.so.2 is a symlink into /lib/x86_64-linux-gnu;
# the copy above made it a file, which is all the kernel and ldd-listed paths need.

cat >"$fs/etc/passwd" <<'P'
root:x:0:0:root:/root:/bin/sh
soaprl:x:10001:10001:soap-rl:/var/lib/soaprl:/bin/sh
nobody:x:65534:65534:nobody:/nonexistent:/bin/sh
P
cat >"$fs/etc/group" <<'G'
root:x:0:
soaprl:x:10001:
nogroup:x:65534:
G
echo "hosts: files dns" >"$fs/etc/nsswitch.conf"
chmod 1777 "$fs/tmp"
chmod 0755 "$fs/var/lib/soaprl" "$fs/var/lib/soaprl/run"

tarball=$work/rootfs.tar
# Reproducible: same inputs, same bytes. Owners numeric; the run dir belongs to soaprl so a
# fresh named volume mounted there (Docker copies the image's directory) is writable.
tar --sort=name --mtime='2020-01-01 00:00Z' --numeric-owner --owner=0 --group=0 \
    --exclude=./var/lib/soaprl -C "$fs" -cf "$tarball" .
tar --sort=name --mtime='2020-01-01 00:00Z' --numeric-owner --owner=10001 --group=10001 \
    -C "$fs" -rf "$tarball" ./var/lib/soaprl
digest=$(sha256sum "$tarball" | cut -c1-64)

existing=$(docker images -q --filter "label=soaprl.rootfs=$digest" "$image" | head -n1)
if [ -n "$existing" ]; then
    docker tag "$existing" "$image:$tag"
    docker tag "$existing" "$image:latest"
    echo "build-image: $image:$tag is up to date ($existing, rootfs sha256 ${digest:0:12})"
    exit 0
fi

previous=$(docker images -q "$image:$tag")
size=$(du -h "$tarball" | cut -f1)
id=$(docker import \
    --change "LABEL soaprl.rootfs=$digest" \
    --change "LABEL org.opencontainers.image.revision=$tag" \
    --change 'USER 10001:10001' \
    --change 'WORKDIR /var/lib/soaprl' \
    --change "ENV PATH=/usr/local/bin:/bin LD_LIBRARY_PATH=$libdir RAYON_NUM_THREADS=1$assets_env" \
    --change 'ENTRYPOINT ["/usr/local/bin/soaprl-entrypoint"]' \
    --change 'CMD ["learner"]' \
    --change 'EXPOSE 50051' \
    --message "soap-rl $tag: learner + actor + their ldd libraries" \
    "$tarball" "$image:$tag")
docker tag "$id" "$image:latest"
# The image this tag pointed to before (other binaries, same commit): removed once untagged.
if [ -n "$previous" ] && [ -z "$(docker image inspect -f '{{join .RepoTags ","}}' "$previous" 2>/dev/null)" ]; then
    docker rmi "$previous" >/dev/null 2>&1 || true
fi
echo "build-image: built $image:$tag and $image:latest (${id:7:12}, rootfs $size, sha256 ${digest:0:12})"
for lib in $libs; do echo "  $lib"; done
