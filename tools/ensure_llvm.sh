#!/bin/sh
# Make sure Dr.Jit's LLVM backend finds a usable shared libLLVM (>= 16; 19 is tested).
# drjit looks at $DRJIT_LIBLLVM_PATH, then libLLVM.so, then the highest /usr/lib/<arch>/libLLVM*.so.*
set -e
if [ -n "$DRJIT_LIBLLVM_PATH" ] && [ -e "$DRJIT_LIBLLVM_PATH" ]; then exit 0; fi
for f in /usr/lib/*-linux-gnu/libLLVM-19.so* /usr/lib/*-linux-gnu/libLLVM.so.19* /usr/lib/*-linux-gnu/libLLVM-1[6-9].so* /usr/lib/*-linux-gnu/libLLVM-2[0-9].so*; do
    [ -e "$f" ] && exit 0
done
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "reflectfit set-up: installing libllvm19 (Dr.Jit's LLVM backend needs libLLVM >= 16) ..."
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq libllvm19 >/dev/null
    echo "reflectfit set-up: libllvm19 installed."
    exit 0
fi
echo "reflectfit set-up: no libLLVM >= 16 found. Install one (Debian/Ubuntu: 'sudo apt-get install libllvm19')," >&2
echo "  or point DRJIT_LIBLLVM_PATH at an existing libLLVM-16..19 shared library, then run make again." >&2
exit 1
