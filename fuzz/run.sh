#!/usr/bin/env bash
# Runs every fuzz target for a while: `fuzz/run.sh SECONDS` (each), or `fuzz/run.sh --runs N`
# (executions each); targets may be named after the budget. `--no-trace-compares` first builds
# without libFuzzer's comparison tracing, in a target dir of its own: for long runs of the
# numeric targets (`calibration_csv`, `config`), whose tight loops it slows 2-7x. New inputs go
# to fuzz/corpus/TARGET, crashes to fuzz/artifacts/TARGET; the run fails on the first crash, hang
# or allocation over the limits. Needs a nightly toolchain and cargo-fuzz; without a nightly it
# says so and exits 0, except under CI (`CI` set), where a fuzz run that cannot happen fails.
set -euo pipefail
cd "$(dirname "$0")"

if ! rustup run nightly rustc --version >/dev/null 2>&1; then
  if [ -n "${CI:-}" ]; then
    echo "fuzz: no nightly toolchain on this machine, and CI must fuzz (rustup toolchain install nightly)" >&2
    exit 1
  fi
  echo "fuzz: no nightly toolchain on this machine: skipped (cargo fuzz needs nightly)"
  exit 0
fi
if ! command -v cargo-fuzz >/dev/null 2>&1; then
  echo "installing: cargo-fuzz (crates.io)"
  cargo install -q --locked cargo-fuzz || { echo "fuzz: cannot install cargo-fuzz (is crates.io reachable?)" >&2; exit 1; }
fi

build_flags=()
target_dir_suffix=fuzz
if [ "${1:-}" = "--no-trace-compares" ]; then
  build_flags=(--no-trace-compares)
  target_dir_suffix=fuzz-fast
  shift
fi

budget=(-max_total_time=30)
case "${1:-}" in
  --runs) budget=(-runs="$2"); shift 2 ;;
  [0-9]*) budget=(-max_total_time="$1"); shift ;;
esac
targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi

# A target dir of its own: nightly and sanitizer flags must not invalidate the stable build's.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/omicron-target}/$target_dir_suffix"
# Without a sanitizer: Rust's own checks (bounds, overflow with debug assertions, which cargo
# fuzz turns on) catch what an address sanitizer would in safe code, at three times the rate.
cargo +nightly fuzz build -s none --debug-assertions "${build_flags[@]}"
bin="$CARGO_TARGET_DIR/$(rustc -vV | sed -n 's/^host: //p')/release"

for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "fuzz: $t (${budget[*]})"
  # 2 GiB resident, and 1 GiB in one allocation (which libFuzzer checks only under a sanitizer:
  # the targets' own heap, `LimitedHeap`, enforces it here).
  "$bin/$t" "corpus/$t" "seeds/$t" -artifact_prefix="artifacts/$t/" "${budget[@]}" \
    -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10 -print_final_stats=1 2>"artifacts/$t.log" ||
    { tail -40 "artifacts/$t.log"; echo "fuzz: $t failed: see fuzz/artifacts/$t/" >&2; exit 1; }
  grep -E '^stat::number_of_executed_units|^Done' "artifacts/$t.log" | tr '\n' ' '
  echo
done
