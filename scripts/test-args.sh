# Sourced by scripts/test and scripts/test-wheel (not run on its own): sets
# pytest_args, the arguments they give pytest: the caller's, unchanged, and the
# parallel default before them.
#
# The default: the suite runs in pytest-xdist workers, one per core this
# process may run on (nproc, which counts the CPU affinity: taskset and
# container cpusets), so `-n <cores>` is added, unless the arguments (or
# PYTEST_ADDOPTS)
#   - choose the workers themselves: -n N, -nN, --numprocesses N (-n 0: none);
#   - turn xdist off: -p no:xdist;
#   - ask for a debugger (--pdb, --trace), which needs the test in this process;
#   - name a single test (one argument with ::, and no test file or folder
#     besides), which starting the workers would only slow down;
# or the machine has a single core.  A line on stderr says which was taken.
# --collect-only collects in this process either way (xdist distributes runs,
# not collection).

pytest_args=("$@")
_test_args_cores="$(nproc 2>/dev/null || echo 1)"
_test_args_reason=""
_test_args_ids=0
_test_args_paths=0
_test_args_prev=""
read -ra _test_args_addopts <<< "${PYTEST_ADDOPTS:-}"  # split into words, as pytest splits it
for _test_args_a in "${_test_args_addopts[@]}" "$@"; do
  case "$_test_args_a" in
    -n|-n*|--numprocesses|--numprocesses=*) _test_args_reason="the workers given" ;;
    -pno:xdist|-p=no:xdist) _test_args_reason="xdist turned off" ;;
    no:xdist) [ "$_test_args_prev" = "-p" ] && _test_args_reason="xdist turned off" ;;
    --pdb|--trace) _test_args_reason="a debugger" ;;
    *::*) _test_args_ids=$((_test_args_ids + 1)) ;;
    -*) ;;
    *) [ -e "$_test_args_a" ] && _test_args_paths=$((_test_args_paths + 1)) ;;
  esac
  _test_args_prev="$_test_args_a"
done
if [ -z "$_test_args_reason" ] && [ "$_test_args_ids" -eq 1 ] && [ "$_test_args_paths" -eq 0 ]; then
  _test_args_reason="a single test"
fi
if [ -z "$_test_args_reason" ] && [ "$_test_args_cores" -lt 2 ]; then
  _test_args_reason="a single core"
fi
if [ -z "$_test_args_reason" ]; then
  pytest_args=(-n "$_test_args_cores" "${pytest_args[@]}")
  echo "scripts/$(basename "$0"): pytest -n $_test_args_cores (pytest-xdist, one worker per core; -n N or -p no:xdist to choose)" >&2
else
  echo "scripts/$(basename "$0"): pytest without the parallel default ($_test_args_reason)" >&2
fi
unset _test_args_addopts _test_args_cores _test_args_reason _test_args_ids _test_args_paths _test_args_prev _test_args_a
