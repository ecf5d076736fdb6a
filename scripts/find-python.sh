#!/usr/bin/env bash
# Print the path of a Python >= 3.12 interpreter: first one on PATH, then pyenv's installed versions.
# Exit 1 with an explanation when there is none.
set -u
MIN_MINOR=12

is_good() {
  "$1" -c "import sys; sys.exit(0 if sys.version_info >= (3, $MIN_MINOR) else 1)" >/dev/null 2>&1
}

candidates=()
for name in python3.14 python3.13 python3.12 python3 python; do
  path=$(command -v "$name" 2>/dev/null) && candidates+=("$path")
done
pyenv_root=${PYENV_ROOT:-}
if [ -z "$pyenv_root" ] && command -v pyenv >/dev/null 2>&1; then
  pyenv_root=$(pyenv root 2>/dev/null)
fi
[ -n "$pyenv_root" ] || pyenv_root="$HOME/.pyenv"
if [ -d "$pyenv_root/versions" ]; then
  # Oldest first: the lowest version >= 3.12 is the one constraints.txt was resolved with.
  for dir in $(ls -1 "$pyenv_root/versions" | sort -t. -k1,1n -k2,2n -k3,3n); do
    for exe in "$pyenv_root/versions/$dir/bin/python3" "$pyenv_root/versions/$dir/bin/python"; do
      [ -x "$exe" ] && candidates+=("$exe")
    done
  done
fi

for exe in "${candidates[@]}"; do
  if is_good "$exe"; then
    echo "$exe"
    exit 0
  fi
done

cat >&2 <<MSG
bayes-home needs Python 3.$MIN_MINOR or newer (JAX and ArviZ 1.x require it), and none was found.
Looked on PATH (python3.14 … python3, python) and in ${pyenv_root}/versions.
Install one, e.g. 'pyenv install 3.12', or put a python3.12+ on PATH, then run make again.
MSG
exit 1
