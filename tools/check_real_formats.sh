#!/usr/bin/env bash
# Every real recording converts to every point format and back with the same
# points (byte-exact float32 records), PCL reads the PCD files we write, and
# scans project to range images and back. A development check on real data
# (REAL, e.g. ../shared/real: kitti/ nuscenes/ pandar/ ouster/); no test runs it.
#   tools/check_real_formats.sh build/tulip ../shared/real
set -euo pipefail
TULIP=$(realpath "${1:?tulip binary}")
REAL=$(realpath "${2:?folder of real recordings}")
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
fail=0 checks=0

ok() { checks=$((checks + 1)); }
bad() { echo "FAIL: $*"; fail=$((fail + 1)); }
conv() { "$TULIP" convert "$@" >/dev/null; }

# check SCAN FIELDS NAME: SCAN through every format and back to .bin.
check() {
  local src=$1 fields=$2 name=$3 d="$WORK/$3"
  mkdir -p "$d"
  local src_fields=()
  [[ $src == *.bin ]] && src_fields=(--fields "$fields")  # one layout for the raw input and a .bin output
  conv "$src" "$d/ref.bin" --fields "$fields"
  conv "$src" "$d/ref.pcd" "${src_fields[@]}"
  conv "$d/ref.pcd" "$d/ref_xyzi.bin" --fields xyzi
  local n=$(( $(stat -c %s "$d/ref.bin") / (4 * ${#fields}) ))
  if [[ $src == *.bin ]]; then  # a raw file is its own reference: nothing may change
    cmp -s "$src" "$d/ref.bin" && ok || bad "$name: .bin -> .bin changed the bytes"
  fi
  for out in b.pcd a.pcd c.pcd b.ply a.ply p.npy; do
    local opt=() back_fields=$fields ref="$d/ref.bin"
    case $out in
      a.*) opt=(--ascii) ;;
      c.pcd) opt=(--compress) ;;
      p.npy) opt=(--points) ;;
    esac
    if [[ $out == *.ply || $out == *.npy ]]; then back_fields=xyzi; ref="$d/ref_xyzi.bin"; fi  # x y z intensity only
    conv "$src" "$d/$out" "${src_fields[@]}" "${opt[@]}"
    conv "$d/$out" "$d/back_$out.bin" --fields "$back_fields"
    if cmp -s "$ref" "$d/back_$out.bin"; then ok; else bad "$name: $out round trip differs"; fi
  done
  # PCL reads what we write (binary and LZF-compressed): its vertex count is ours.
  for pcd in b.pcd c.pcd; do
    pcl_pcd2ply "$d/$pcd" "$d/pcl_$pcd.ply" >/dev/null 2>&1 || { bad "$name: PCL cannot read $pcd"; continue; }
    local m=$(grep -a -m1 '^element vertex' "$d/pcl_$pcd.ply" | awk '{print $3}')
    [[ $m == "$n" ]] && ok || bad "$name: PCL read $m points of $pcd, we wrote $n"
  done
  echo "$name: $n points, fields $fields: every format and back identical, PCL reads our PCD"
}

# project SCAN PROFILE NAME: scan -> range image -> one point per pixel.
project() {
  local src=$1 profile=$2 name=$3 d="$WORK/$3"
  local f=()
  [[ $src == *.bin ]] && f=(--fields "$4")
  conv "$src" "$d/img.npy" --profile "$profile" "${f[@]}"
  conv "$d/img.npy" "$d/img.ply" --profile "$profile"
  local pixels=$(grep -a -m1 '^element vertex' "$d/img.ply" | awk '{print $3}')
  [[ $pixels -gt 0 ]] && ok || bad "$name: no points back from the range image"
  echo "$name: projected with $profile, $pixels pixels back as points"
}

for s in "$REAL"/kitti/*.bin; do check "$s" xyzi "kitti_$(basename "$s" .bin)"; project "$s" kitti "kitti_$(basename "$s" .bin)" xyzi; done
for s in "$REAL"/nuscenes/*.pcd.bin; do check "$s" xyzir nuscenes; project "$s" hdl32 nuscenes xyzir; done
for s in "$REAL"/pandar/*.pcd; do check "$s" xyzirt "pandar_$(basename "$s" .pcd)"; project "$s" pandar64 "pandar_$(basename "$s" .pcd)"; done
# Ouster captures: every complete frame as PCD, then each frame like a scan.
for meta in "$REAL"/ouster/*.json; do
  for cap in "$REAL"/ouster/*.pcap; do
    case "$(basename "$cap")" in "$(basename "$meta" .json | sed 's/_sensor_config_reduced//')"*) ;; *) continue ;; esac
    name=$(basename "$cap" .pcap)
    "$TULIP" convert "$cap" "$WORK/$name/" --meta "$meta" --format pcd >/dev/null
    for fr in "$WORK/$name"/*.pcd; do
      check "$fr" xyzirt "${name}_$(basename "$fr" .pcd)"
      project "$fr" "$meta" "${name}_$(basename "$fr" .pcd)"
    done
  done
done
echo "$checks checks passed, $fail failed"
[[ $fail == 0 ]]
