#!/usr/bin/env bash
# Checks that every tracked C++ file (*.cc, *.h) is formatted as .clang-format says,
# without changing any: lists the files clang-format would change and exits 1 if there
# is one (2 if clang-format itself fails). Fix with `clang-format -i <file>`.
#   CLANG_FORMAT  the clang-format to use (default clang-format)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
clang_format=${CLANG_FORMAT:-clang-format}
command -v "$clang_format" > /dev/null || { echo "error: $clang_format not found" >&2; exit 2; }

mapfile -d '' files < <(git ls-files -z -- '*.cc' '*.h')
((${#files[@]})) || { echo "no tracked *.cc or *.h files"; exit 0; }
# One run over all files; each unformatted spot is reported as
# "<file>:<line>:<col>: error: code should be clang-formatted".
status=0
output=$("$clang_format" --dry-run --Werror "${files[@]}" 2>&1) || status=$?
offenders=$(sed -n 's/^\(.*\):[0-9]*:[0-9]*: error: code should be clang-formatted.*/\1/p' <<< "$output" \
  | sort -u)
if [ -n "$offenders" ]; then
  echo "not formatted (clang-format --dry-run --Werror), $(wc -l <<< "$offenders") file(s):"
  sed 's/^/  /' <<< "$offenders"
  exit 1
fi
if [ "$status" -ne 0 ]; then
  echo "$output" >&2
  echo "error: $clang_format failed" >&2
  exit 2
fi
echo "format ok: ${#files[@]} tracked *.cc and *.h files"
