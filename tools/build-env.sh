# The build's environment and the download helper, shared by tools/test.sh and tools/lint.sh
# (sourced, not run).
# A target directory outside the clone serves as a cache between runs on the same machine;
# a fresh machine builds everything from scratch here.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/bevy_voca/target}"
export CARGO_TERM_COLOR=never
# a one-off build of everything: incremental compilation's bookkeeping only costs time here
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
# a faster linker for the many large test binaries, where present (tools/test.sh installs
# them; without them a plain `cc` links)
if command -v clang >/dev/null && command -v mold >/dev/null; then
  export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_LINKER="${CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_LINKER:-clang}"
  export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS="${CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS:--C link-arg=-fuse-ld=mold}"
fi

# `download NAME COMMAND…`: runs the download, saying which one failed; VOCA_CI_FAIL_DOWNLOAD=NAME
# makes it fail on purpose, to check that a failed download stops the run
download() {
  local name="$1"; shift
  if [ "${VOCA_CI_FAIL_DOWNLOAD:-}" = "$name" ]; then
    echo "$(basename "$0"): the $name download fails on purpose (VOCA_CI_FAIL_DOWNLOAD=$name)" >&2
    return 1
  fi
  "$@" || { echo "$(basename "$0"): the $name download failed" >&2; return 1; }
}
