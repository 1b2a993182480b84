#!/usr/bin/env bash
# Proves that vendor/rapier3d is the crates.io release of rapier3d 0.36.1 plus the patches in
# vendor/rapier3d/patches, applied in order, and nothing else, and that the files they change are
# rustfmt-clean.
#
# The release is the crate file crates.io serves (its sha256 is the index's checksum), taken
# from cargo's download cache when it is there and downloaded otherwise. Of the release, the
# vendored crate keeps no examples and no lock file, and of its tests only the multibody ones
# (the rest exercise code the patches do not touch and need dev-dependencies the patched
# manifest drops); the files the project adds beside the crate (VGRASP.md, UPSTREAM.md,
# LICENSE-APACHE, patches/, Cargo.lock for its tests) are named below.
#
# Usage: scripts/check-vendor.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
vendor="$root/vendor/rapier3d"
name=rapier3d-0.36.1
sha256=033e2edc815d61ab97bd74ed5d1cbea5ebe575218774a7cfedbd3551f0033317
url="https://static.crates.io/crates/rapier3d/$name.crate"
keep_tests="multibody_armature multibody_coupling multibody_coupling_topology multibody_dof_inertia
multibody_spring issue_954_multibody_parallel_contact issue_968_multibody_weld_settle"
added="VGRASP.md UPSTREAM.md LICENSE-APACHE patches Cargo.lock"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

crate=""
for c in "${CARGO_HOME:-$HOME/.cargo}"/registry/cache/*/"$name.crate"; do
    if [ -f "$c" ] && echo "$sha256  $c" | sha256sum --check --status; then
        crate="$c"
        break
    fi
done
if [ -z "$crate" ]; then
    crate="$tmp/$name.crate"
    curl --fail --silent --show-error --location --retry 3 -o "$crate" "$url"
    if ! echo "$sha256  $crate" | sha256sum --check --status; then
        echo "check-vendor: $url does not have the sha256 crates.io's index gives ($sha256)" >&2
        exit 1
    fi
fi

tar -xzf "$crate" -C "$tmp"
src="$tmp/$name"
rm -rf "$src/examples" "$src/Cargo.lock"
for t in "$src"/tests/*.rs; do
    n="$(basename "$t" .rs)"
    case " $(echo $keep_tests) " in
        *" $n "*) ;;
        *) rm "$t" ;;
    esac
done
for p in "$vendor"/patches/*.patch; do
    if ! (cd "$src" && git apply --whitespace=nowarn "$p"); then
        echo "check-vendor: $p does not apply to $name (after the ones before it)" >&2
        exit 1
    fi
done

exclude=()
for a in $added; do
    exclude+=(--exclude "$a")
done
if ! diff -r "${exclude[@]}" "$src" "$vendor" >"$tmp/diff"; then
    echo "check-vendor: vendor/rapier3d differs from $name plus its patches:" >&2
    head -50 "$tmp/diff" >&2
    exit 1
fi
# the files the patches change are rustfmt-clean, as the release's are
changed=$(cat "$vendor"/patches/*.patch | sed -n 's|^+++ b/\(.*\.rs\)$|\1|p' | sort -u)
for f in $changed; do
    if ! rustfmt --edition 2024 --check "$vendor/$f" >"$tmp/fmt" 2>&1; then
        echo "check-vendor: vendor/rapier3d/$f is not rustfmt-clean:" >&2
        head -20 "$tmp/fmt" >&2
        exit 1
    fi
done
echo "check-vendor: vendor/rapier3d is $name plus $(ls "$vendor"/patches/*.patch | wc -l) patches" >&2
