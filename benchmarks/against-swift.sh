#!/usr/bin/env bash
# vesph against SWIFT, side by side on this machine: see benchmarks/README.md.
#
#   benchmarks/against-swift.sh SWIFT_BUILD_DIR [--n N] [--threads 1,2] [--rounds 3] [--steps 5]
#                               [--pairs disph:pressure-energy,ssph:minimal] [--workdir DIR] [--swift-args ARGS]
#
# SWIFT_BUILD_DIR holds one SWIFT build directory per hydro scheme, named as its --with-hydro
# (pressure-energy/, minimal/, ...), each with its `swift` binary. Prints a Markdown table on stdout,
# progress on stderr. PYTHON (default: python3) must be the Python vesph and h5py are installed in.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
prog="against-swift"
py="${PYTHON:-python3}"

die() { echo "$prog: error: $*" >&2; exit 2; }

if [[ $# -lt 1 || "$1" == -* ]]; then
    case "${1:-}" in
        -h|--help) exec "$py" "$here/against_swift.py" --help ;;
    esac
    die "usage: $0 SWIFT_BUILD_DIR [--n N] [--threads 1,2] [--rounds 3] [--steps 5] (see --help)"
fi
build="$1"; shift
[[ -d "$build" ]] || die "SWIFT build directory '$build' does not exist (see benchmarks/README.md)"
command -v "$py" >/dev/null 2>&1 || die "no '$py' on PATH (set PYTHON to the Python vesph is installed in)"
[[ -x /usr/bin/time ]] || die "/usr/bin/time is missing (apt-get install time)"
"$py" -c "import vesph, h5py" 2>/dev/null || die "'$py' cannot import vesph and h5py (set PYTHON)"

# the swift binaries of the pairings are checked (one line each) by the Python half
exec "$py" "$here/against_swift.py" "$build" "$@"
