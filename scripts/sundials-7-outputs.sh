#!/usr/bin/env bash
# Regenerate tests/data/*-7.1.1.out: SUNDIALS' C examples (the 6.4.1 sources Debian ships in
# libsundials-dev) compiled against SUNDIALS 7.1.1, the version sundials-sys 0.6 vendors.
#
# The sources change only where SUNDIALS 7 requires it: SUNContext_Create takes SUN_COMM_NULL
# instead of NULL, and the names 7 removed (realtype, booleantype, RCONST) are mapped to their
# replacements with -D. SUNDIALS 7.1.1 is built from sundials-sys' vendored copy with cmake,
# CVODE and CVODES both (sundials-sys builds CVODES only), into $SUNDIALS7_PREFIX (default: a
# temporary directory; pass an existing install to skip the build).
set -euo pipefail
cd "$(dirname "$0")/.."
examples=/usr/share/doc/libsundials-dev/examples
[ -d "$examples" ] || { echo "no $examples: install libsundials-dev" >&2; exit 2; }
src=$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/sundials-sys-0.6.2/vendor 2>/dev/null | head -n 1)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=${SUNDIALS7_PREFIX:-$work/install}
if [ ! -f "$prefix/include/sundials/sundials_config.h" ]; then
  [ -n "$src" ] || { echo "sundials-sys 0.6.2's source is not in the cargo registry (cargo fetch)" >&2; exit 2; }
  echo "building SUNDIALS 7.1.1 from $src into $prefix"
  { cmake -S "$src" -B "$work/build" -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DBUILD_CVODE=ON -DBUILD_CVODES=ON -DBUILD_ARKODE=OFF -DBUILD_IDA=OFF -DBUILD_IDAS=OFF \
      -DBUILD_KINSOL=OFF -DBUILD_SHARED_LIBS=OFF -DBUILD_STATIC_LIBS=ON -DEXAMPLES_ENABLE_C=OFF &&
    cmake --build "$work/build" --target install -j "$(nproc)"; } > "$work/cmake.log" 2>&1 \
    || { cat "$work/cmake.log" >&2; exit 1; }
fi
grep -q 'SUNDIALS_VERSION "7.1.1"' "$prefix/include/sundials/sundials_config.h" \
  || { echo "$prefix is not SUNDIALS 7.1.1" >&2; exit 2; }

for example in cvode/serial/cvRoberts_dns cvode/serial/cvRoberts_dns_uw cvode/serial/cvRoberts_dns_constraints \
               cvode/serial/cvRoberts_dns_negsol cvode/serial/cvDirectDemo_ls cvode/serial/cvAdvDiff_bnd \
               cvodes/serial/cvsDirectDemo_ls; do
  name=$(basename "$example")
  case $example in cvodes/*) lib=cvodes ;; *) lib=cvode ;; esac
  sed 's/SUNContext_Create(NULL,/SUNContext_Create(SUN_COMM_NULL,/' "$examples/$example.c" > "$work/$name.c"
  cc -O2 -Drealtype=sunrealtype -Dbooleantype=sunbooleantype '-DRCONST(x)=SUN_RCONST(x)' \
    -I"$prefix/include" "$work/$name.c" -o "$work/$name" -L"$prefix/lib" \
    -lsundials_$lib -lsundials_nvecserial -lsundials_sunmatrixdense -lsundials_sunmatrixband \
    -lsundials_sunlinsoldense -lsundials_sunlinsolband -lsundials_sunnonlinsolnewton \
    -lsundials_sunnonlinsolfixedpoint -lsundials_core -lm
  (cd "$work" && "./$name") > "tests/data/$name-7.1.1.out"
  published="$examples/$example.out"
  if cmp -s "tests/data/$name-7.1.1.out" "$published"; then verdict="the same as"
  elif diff -bq "tests/data/$name-7.1.1.out" "$published" >/dev/null; then verdict="white space apart, the same as"
  else verdict="different from"; fi
  echo "tests/data/$name-7.1.1.out: $verdict the published 6.4.1 output"
done
