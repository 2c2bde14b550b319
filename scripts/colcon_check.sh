#!/usr/bin/env bash
# The colcon job of scripts/test: the ROS-workspace route, checked in a fresh workspace.
#   1. copy the package (the files a clone has) into WS/src/softarm_model
#   2. colcon build
#   3. colcon test, bounded: the lint and the workspace tests only (COLCON_PYTEST_ARGS)
#   4. colcon test as a ROS user runs it, without .venv: a Python with the same packages but
#      no venv beside it (no bin/activate, no softarm or shape_node next to it) and PATH
#      without the venv; the docs tests and the executables tests (PLAIN_PYTEST_ARGS) must
#      pass, none skipped, with the executables of the install space
#   5. install/softarm_model/lib/softarm_model/{shape_node,softarm} exist, share/ has the data
#   6. `softarm solve --t1 7.43` from the installed tree prints the reference tip
# Needs the venv on PATH (colcon-common-extensions is pinned in requirements.txt).
# Prints one line per check and ends with "colcon job: N passed, M failed"; exit 1 if any failed.
set -uo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv_bin="$(dirname "$(command -v python)")"
tests="${COLCON_PYTEST_ARGS:-test/test_flake8.py test/test_pep257.py test/test_dependencies.py \
test/test_locate.py test/test_node_process.py}"
plain_tests="${PLAIN_PYTEST_ARGS:-test/test_docs.py test/test_reliability_node.py \
test/test_reliability_args.py -k 'README or model.md or ros.md or installed or closed_stdout'}"
ws="$(mktemp -d "${TMPDIR:-/tmp}/softarm_colcon.XXXXXX")"
keep="${SOFTARM_KEEP_WS:-}"
trap '[ -n "$keep" ] || rm -rf "$ws"' EXIT
passed=0
failed=0
check() {   # check NAME COMMAND...: run it, log to WS/NAME.log, count and report
  local name="$1"; shift
  if "$@" >"$ws/$name.log" 2>&1; then
    passed=$((passed + 1)); echo "colcon job: $name ok"
  else
    failed=$((failed + 1)); echo "colcon job: $name FAILED (last lines of its log:)"
    tail -n 25 "$ws/$name.log" | sed 's/^/    /'
  fi
}
in_ws() {   # run a command in the workspace with the install tree sourced, as a user would
  (cd "$ws" && set +u && export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$venv_bin/..}" \
    && . install/setup.bash && "$@")
}
copy() {   # the files a clone has (tracked and new, not ignored); a plain copy without git
  mkdir -p "$ws/src/softarm_model" && cd "$repo" || return 1
  if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    git ls-files -z --cached --others --exclude-standard | tar --null -T - -cf - |
      tar -xf - -C "$ws/src/softarm_model"
  else
    tar --exclude=./.venv --exclude=./build --exclude=./install --exclude=./log \
      --exclude=./out --exclude='*.egg-info' -cf - . | tar -xf - -C "$ws/src/softarm_model"
  fi
}
plain() {   # colcon test in a ROS user's shell: no venv, only install/setup.bash sourced
  local py="$ws/python" site ld summary
  site="$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" &&
    ld="$(python -c 'import os; print(os.environ.get("LD_LIBRARY_PATH", ""))')" &&
    "$(python -c 'import sys; print(sys._base_executable)')" -m venv --without-pip "$py" &&
    rm -f "$py"/bin/activate* "$py"/bin/Activate* || return 1
  # The venv's packages, as a system Python has the distribution's (its .pth files run too).
  echo "import site; site.addsitedir('$site')" \
    >"$("$py/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/deps.pth"
  # shellcheck disable=SC2086  # $plain_tests is a list of pytest arguments
  (cd "$ws" && set +u && unset VIRTUAL_ENV PYTHONPATH &&
    export PATH="$py/bin:/usr/local/bin:/usr/bin:/bin" LD_LIBRARY_PATH="$ld" \
      _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$venv_bin/..}" &&
    . install/setup.bash &&
    python -c 'import sys, os; sys.exit(os.path.exists(os.path.join(os.path.dirname(
sys.executable), "softarm")) or os.path.exists(os.path.join(sys.prefix, "bin", "activate")))' &&
    eval "python -m colcon test --packages-select softarm_model \
      --event-handlers console_direct+ --pytest-args $plain_tests" &&
    python -m colcon test-result --verbose >"$ws/plain_result.txt"); local rc=$?
  cat "$ws/plain_result.txt"
  summary="$(grep '^Summary:' "$ws/plain_result.txt" | tail -n 1)"
  [ "$rc" = 0 ] && grep -qE '^Summary: [1-9][0-9]* tests, 0 errors, 0 failures, 0 skipped' \
    <<<"$summary"
}
tip() {
  local out
  out="$(in_ws install/softarm_model/lib/softarm_model/softarm solve --t1 7.43)" || return 1
  echo "$out"
  grep -q 'x=0.129008 m y=0.061451 m' <<<"$out" && grep -q 'status=ok' <<<"$out" &&
    in_ws python -c "import softarm_model, sys; f = softarm_model.__file__; print(f);
sys.exit(not f.startswith('$ws/install/'))"
}
installed() {
  local share="$ws/install/softarm_model/share/softarm_model" exe
  for exe in shape_node softarm; do
    [ -x "$ws/install/softarm_model/lib/softarm_model/$exe" ] || { echo "no $exe"; return 1; }
  done
  for f in package.xml LICENSE config/softarm.yaml launch/shape.launch.xml \
      launch/shape.launch.py rviz/softarm.rviz foxglove/softarm_layout.json \
      bags/sweep_friction/metadata.yaml docs/model.md docs/ros.md; do
    [ -f "$share/$f" ] || { echo "not installed: share/softarm_model/$f"; return 1; }
  done
  in_ws python -c "from softarm_model.ros.locate import find_executable as f
assert f('shape_node') == '$ws/install/softarm_model/lib/softarm_model/shape_node', f()"
}
check copy copy
# shellcheck disable=SC2086  # $tests is a list of pytest arguments
check build bash -c "cd '$ws' && colcon build --event-handlers console_direct+"
check test in_ws bash -c "colcon test --event-handlers console_direct+ --pytest-args $tests \
  && colcon test-result --verbose"
check plain plain
check installed installed
check solve tip
echo "colcon job: $passed passed, $failed failed"
[ "$failed" = 0 ]
