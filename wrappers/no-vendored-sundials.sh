#!/bin/sh
# Stands in for CMake during the build: sundials-sys only calls CMake to build its vendored
# SUNDIALS, which happens only when Debian's SUNDIALS headers are missing or too old.
echo "error: Debian's SUNDIALS 6.x was not found (need /usr/include/cvodes/cvodes.h and" >&2
echo "       /usr/lib/x86_64-linux-gnu/libsundials_cvodes.so). Install it with:" >&2
echo "       apt-get install libsundials-dev   (or run: make deps)" >&2
echo "       pddsim never builds a vendored SUNDIALS." >&2
exit 1
