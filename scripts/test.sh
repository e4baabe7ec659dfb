#!/usr/bin/env bash
# Sets up teamstack with its test dependencies and runs the whole test suite:
# the C++ unit tests (ctest, core built without Python) and the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet ".[test]" --config-settings=cmake.define.TEAMSTACK_WERROR=ON
prefix=$(python3 -c "import sys, os; print(next(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix', 'include', 'eigen3'))))")
cmake -S . -B build/cpp-tests -DTEAMSTACK_BUILD_TESTS=ON -DTEAMSTACK_BUILD_PYTHON=OFF -DTEAMSTACK_WERROR=ON \
      -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" > /dev/null
cmake --build build/cpp-tests -j 2
ctest --test-dir build/cpp-tests --output-on-failure
# The same C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer (core without Python),
# stopping at the first report (docs/reliability.md#sanitizers).
start=$(date +%s)
cmake -S . -B build/cpp-asan -DTEAMSTACK_BUILD_TESTS=ON -DTEAMSTACK_BUILD_PYTHON=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer" \
      -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" -DCMAKE_PREFIX_PATH="$prefix" > /dev/null
cmake --build build/cpp-asan -j 2
ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
      ctest --test-dir build/cpp-asan --output-on-failure
echo "sanitizers (build + run): $(( $(date +%s) - start )) s"
python3 -m ruff check src tests bench examples   # lint (pyproject.toml [tool.ruff])
# Types (pyproject.toml [tool.mypy]) against the core's stub as the build wrote it (nanobind stubgen, CMakeLists.txt).
start=$(date +%s)
cp "$(python3 -c 'import os, teamstack; print(os.path.dirname(teamstack.__file__))')/_core.pyi" src/teamstack/
python3 -m mypy
echo "mypy: $(( $(date +%s) - start )) s"
python3 -m pytest -q -p no:cacheprovider
# The API reference from the docstrings (docs/api), warnings as errors.
start=$(date +%s)
python3 -m sphinx -E -W --keep-going -q -b html docs/api build/docs
echo "API reference (build/docs/index.html): $(( $(date +%s) - start )) s"
# Coverage-guided fuzzing of the scenario loader for a fixed budget (docs/reliability.md#fuzzing-the-scenario-loader).
start=$(date +%s)
python3 fuzz/fuzz_scenario.py -max_total_time=20 -print_final_stats=1
echo "fuzz (20 s budget, with start-up): $(( $(date +%s) - start )) s"
