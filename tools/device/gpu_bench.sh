#!/usr/bin/env bash
# The numbers for benches/RESULTS.md from a machine with a real GPU, in one run:
#   tools/device/gpu_bench.sh [OUT_DIR]        (default bench-out/)
# Writes, for the adapter hpps picks (HPPS_ADAPTER=SUBSTRING picks another):
#   devices.txt, devices.json       `hpps devices`
#   conv.txt                        `cargo bench --bench conv` (every conv kernel, layer shapes)
#   <model>.<kernel>.json           `hpps bench --model <model> --json --per-layer` with
#                                   HPPS_CONV=<kernel>, for yolov5n yolov5s hrnet-w32 hpps-frame
#                                   and tiled subgroup direct
#   <model>.<kernel>.log            its stderr (and the error, if the kernel cannot run there)
#   <model>.f16.json / .log         the adapter's default kernel with --precision f16
#   <model>.autotune.json / .log    the same with --autotune; autotune.json is the tuning cache

# It refuses to start if any of those files exists, so earlier results are never replaced.
# RUNS=N sets the timed runs per model (default 10); MODELS="..." and KERNELS="..." narrow the
# lists; EXTRAS="f16 autotune" (the default) picks the extra configurations. Send OUT_DIR back
# with the issue.
set -euo pipefail

out="${1:-bench-out}"
runs="${RUNS:-10}"
read -r -a models <<< "${MODELS:-yolov5n yolov5s hrnet-w32 hpps-frame}"
read -r -a kernels <<< "${KERNELS:-tiled subgroup direct}"
read -r -a extras <<< "${EXTRAS-f16 autotune}"

cd "$(dirname "$0")/../.."

planned=(devices.txt devices.json conv.txt autotune.json)
for m in "${models[@]}"; do
    for k in "${kernels[@]}" "${extras[@]}"; do
        planned+=("$m.$k.json" "$m.$k.log")
    done
done
clash=()
for f in "${planned[@]}"; do
    if [ -e "$out/$f" ]; then clash+=("$out/$f"); fi
done
if [ "${#clash[@]}" -gt 0 ]; then
    echo "gpu_bench.sh: refusing to overwrite ${clash[*]}" >&2
    echo "gpu_bench.sh: move them away or name another folder: $0 OTHER_DIR" >&2
    exit 1
fi
mkdir -p "$out"
set -o noclobber   # a file that appears meanwhile is still never replaced

echo "building (release)..." >&2
cargo build --release --quiet
hpps=target/release/hpps

"$hpps" devices > "$out/devices.txt"
"$hpps" devices --json > "$out/devices.json"
cat "$out/devices.txt"

echo "conv kernel bench..." >&2
cargo bench --quiet --bench conv > "$out/conv.txt"
cat "$out/conv.txt"

failed=0
# One benchmark: model $1 under the name $2, with the environment and flags that follow.
# A configuration this adapter cannot run (subgroup without 8-lane subgroups) is an error
# that names why; keep it in the log and go on with the rest.
bench() {
    local m="$1" name="$2"
    shift 2
    local json="$out/$m.$name.json"
    echo "bench $m ($name)..." >&2
    if env HPPS_CACHE_DIR="$out" "$@" "$hpps" bench --model "$m" --runs "$runs" --per-layer --json \
        > "$json" 2> "$out/$m.$name.log"; then
        median=$(grep -m1 '"median_s"' "$json" | sed -E 's/.*: *([^,]*),?/\1/')
        printf '%-12s %-9s median %s s\n' "$m" "$name" "$median"
    else
        rm -f "$json"
        printf '%-12s %-9s failed: %s\n' "$m" "$name" "$(tail -n 1 "$out/$m.$name.log")"
        failed=$((failed + 1))
    fi
}
for x in "${extras[@]}"; do
    case "$x" in
        f16 | autotune) ;;
        *) echo "gpu_bench.sh: unknown extra '$x' (f16, autotune)" >&2; exit 1 ;;
    esac
done
for m in "${models[@]}"; do
    for k in "${kernels[@]}"; do
        bench "$m" "$k" HPPS_CONV="$k"
    done
    for x in "${extras[@]}"; do
        case "$x" in
            f16) bench "$m" f16 HPPS_PRECISION=f16 ;;
            autotune) bench "$m" autotune HPPS_AUTOTUNE=1 ;;
        esac
    done
done
echo "results in $out/ ($failed runs failed; see their .log files)" >&2
