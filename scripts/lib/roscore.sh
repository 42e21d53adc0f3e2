# shellcheck shell=bash
# A private ROS master for propeml's scripts (source this file; bash).
#
#   source "$root/scripts/lib/roscore.sh"
#   roscore_start PORT LOG     # refuses 11311 (the shared default) and a port
#                              # something already listens on; starts
#                              # `roscore -p PORT` in its own process group
#                              # (LOG: its output), exports ROS_MASTER_URI, waits
#                              # until the master answers (PROPEML_ROSCORE_WAIT_S,
#                              # default 30 s); exits 1 with the log's tail if not
#   roscore_stop               # SIGINT to its group, SIGTERM after 5 s, SIGKILL
#                              # after 3 more; idempotent
#
# ROS_HOME is the caller's (set it first: roscore writes its logs there). The
# caller's EXIT trap calls roscore_stop after stopping its own nodes.
# ROSCORE_PID: the master's process (group) id while it runs.

ROSCORE_PID=""

# Stops the process group led by PID: SIGINT, SIGTERM after 5 s, SIGKILL after 3 more.
propeml_stop_group() {
  local pid=$1 i
  [[ -n $pid ]] || return 0
  kill -0 "$pid" 2>/dev/null || return 0
  kill -INT -- "-$pid" 2>/dev/null || true
  for i in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM -- "-$pid" 2>/dev/null || true
    for i in $(seq 1 30); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  fi
  kill -KILL -- "-$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
}

# 0 if the master at $ROS_MASTER_URI answers (plain XML-RPC, no ROS client needed).
roscore_answers() {
  python3 - "$ROS_MASTER_URI" <<'PY' 2>/dev/null
import sys, xmlrpc.client
code, _, _ = xmlrpc.client.ServerProxy(sys.argv[1]).getParam('/propeml_script', '/run_id')
sys.exit(0 if code == 1 else 1)
PY
}

roscore_start() {
  local port=$1 log=$2 wait_s=${PROPEML_ROSCORE_WAIT_S:-30} deadline
  if ! [[ $port =~ ^[0-9]+$ ]] || ((port < 1024 || port > 65535)); then
    echo "roscore: port '$port' is not a port in [1024, 65535] (PROPEML_ROS_PORT)" >&2
    exit 2
  fi
  if ((port == 11311)); then
    echo "roscore: 11311 is the shared default master port: use a private one (PROPEML_ROS_PORT)" >&2
    exit 2
  fi
  if python3 -c "import socket, sys; s = socket.socket(); s.settimeout(1); \
sys.exit(0 if s.connect_ex(('127.0.0.1', int(sys.argv[1]))) == 0 else 1)" "$port"; then
    echo "roscore: port $port is already in use (another master?): set PROPEML_ROS_PORT to a free port" >&2
    exit 1
  fi
  export ROS_MASTER_URI="http://127.0.0.1:$port"
  export ROS_HOSTNAME=127.0.0.1
  unset ROS_IP
  setsid roscore -p "$port" >"$log" 2>&1 </dev/null &
  ROSCORE_PID=$!
  deadline=$((SECONDS + wait_s))
  until roscore_answers; do
    if ! kill -0 "$ROSCORE_PID" 2>/dev/null; then
      tail -n 25 "$log" >&2
      echo "roscore: exited before it answered (log: $log)" >&2
      ROSCORE_PID=""
      exit 1
    fi
    if ((SECONDS >= deadline)); then
      tail -n 25 "$log" >&2
      echo "roscore: did not answer on port $port in $wait_s s (log: $log)" >&2
      roscore_stop
      exit 1
    fi
    sleep 0.2
  done
}

roscore_stop() {
  propeml_stop_group "$ROSCORE_PID"
  ROSCORE_PID=""
}
