#!/usr/bin/env bash
# Build an ament_cmake interface package (rosidl) and install it into the virtual environment,
# with the Jazzy wheels' ament/rosidl in the venv or a system ROS 2 Jazzy's (sourced).
# Usage: tools/build_interfaces.sh VENV PACKAGE_DIR BUILD_DIR
# See ../shared/notes/ros2-in-a-venv.md: the wheels' CMake exports carry the build host's Python
# and numpy include paths, which are rewritten to this venv's own before configuring.
set -euo pipefail
venv=$(cd "$1" && pwd)
package_dir=$(cd "$2" && pwd)
build_dir=$3
mkdir -p "$(dirname "$build_dir")"
python="$venv/bin/python"

python_include=$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
numpy_include=$("$python" -c 'import numpy; print(numpy.get_include())')
{ grep -rlE '/opt/python/cp311-cp311/(include/python3.11|lib/python3.11/site-packages/numpy/_core/include)' \
    "$venv/share" --include='*.cmake' 2>/dev/null || true; } | while read -r file; do
  sed -i -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${numpy_include}#g" \
         -e "s#/opt/python/cp311-cp311/include/python3.11#${python_include}#g" "$file"
done

# The venv first; a system ROS 2 Jazzy (set-up 'system') adds its own prefixes after it.
export PATH="$venv/bin:$PATH" CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" \
       AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
cmake -S "$package_dir" -B "$build_dir" -G Ninja \
  -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$python" -DBUILD_TESTING=OFF \
  -DCMAKE_BUILD_TYPE=Release > "$build_dir.configure.log" 2>&1 \
  || { cat "$build_dir.configure.log"; exit 1; }
cmake --build "$build_dir" > "$build_dir.build.log" 2>&1 || { tail -50 "$build_dir.build.log"; exit 1; }
cmake --install "$build_dir" > "$build_dir.install.log" 2>&1 || { tail -50 "$build_dir.install.log"; exit 1; }
echo "built $(basename "$package_dir") into $venv"
