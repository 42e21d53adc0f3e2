#!/usr/bin/env bash
# scripts/rviz_screenshot.sh OUT.png
#
# Headless end to end: the bundled urban mission (first 90 s) played into
# propeml_node, shown by rviz with rviz/propeml.rviz on a private Xvfb, and a
# screenshot of it saved to OUT.png and checked for RSS-coloured pixels.
#
# Builds nothing: PROPEML_BUILD_DIR (default build-release/ of the
# repository) must hold devel/setup.bash and
# devel/lib/propeml/{propeml_node,mission_to_bag}.
#
# Everything runs privately: its own roscore on port $PROPEML_ROS_PORT
# (default 11511; 11311 is refused), ROS_HOME and HOME of rviz in a temp dir,
# its own Xvfb display (picked free by Xvfb -displayfd). Every process it
# starts is stopped on exit.
#
# Environment:
#   PROPEML_BUILD_DIR       the build folder (default build-release)
#   PROPEML_ROS_PORT        roscore port (default 11511)
#   PROPEML_RVIZ_TIMEOUT_S  overall timeout of each wait (default 120)
#   PROPEML_RVIZ_MIN_PIXELS coloured pixels the 3D view must have (default 5000)
#   PROPEML_RVIZ_CONFIG     the rviz config (default rviz/propeml.rviz)
#   PROPEML_KEEP_TMP=1      keep the temp dir (logs, bag, yaml, polls)
#
# Exit status: 0 screenshot saved and it shows the signal map (prints
# "rviz screenshot OUT.png: N coloured pixels"); 1 a step failed or timed out,
# rviz logged an [ERROR] or "Could not load", or the screenshot has too few
# coloured pixels (the reason is printed, with
# the tail of the log concerned); 2 bad command line, missing binaries or tools.
set -euo pipefail

usage() { echo "usage: $0 OUT.png" >&2; exit 2; }
[[ $# -eq 1 ]] || usage
[[ $1 == -h || $1 == --help ]] && { sed -n '2,/^set -euo/{/^#/p}' "$0" | sed 's/^# \{0,1\}//'; exit 0; }

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=lib/roscore.sh
source "$ROOT/scripts/lib/roscore.sh"
OUT=$1
BUILD_DIR=$(realpath -m "${PROPEML_BUILD_DIR:-$ROOT/build-release}")
PORT=${PROPEML_ROS_PORT:-11511}
TIMEOUT_S=${PROPEML_RVIZ_TIMEOUT_S:-120}
MIN_PIXELS=${PROPEML_RVIZ_MIN_PIXELS:-5000}
MISSION=$ROOT/data/missions/urban_seed1
RVIZ_CONFIG=${PROPEML_RVIZ_CONFIG:-$ROOT/rviz/propeml.rviz}

die2() { echo "rviz_screenshot: $*" >&2; exit 2; }
[[ $TIMEOUT_S =~ ^[0-9]+$ && $TIMEOUT_S -gt 0 ]] || die2 "PROPEML_RVIZ_TIMEOUT_S=$TIMEOUT_S is not a positive integer"
[[ $MIN_PIXELS =~ ^[0-9]+$ ]] || die2 "PROPEML_RVIZ_MIN_PIXELS=$MIN_PIXELS is not an integer"
for f in devel/setup.bash devel/lib/propeml/propeml_node devel/lib/propeml/mission_to_bag; do
  [[ -e $BUILD_DIR/$f ]] || die2 "$BUILD_DIR/$f is missing (build propeml_node and mission_to_bag there first)"
done
for t in roscore roslaunch rosbag rostopic rosparam rviz Xvfb import python3; do
  command -v "$t" >/dev/null || die2 "$t not found (scripts/install_deps.sh installs it)"
done
[[ -f $RVIZ_CONFIG ]] || die2 "$RVIZ_CONFIG is missing"
[[ -d $MISSION ]] || die2 "$MISSION is missing"
OUT_DIR=$(dirname "$OUT")
[[ -d $OUT_DIR ]] || die2 "the directory of $OUT does not exist"

T0=$(date +%s.%N)
TMP=$(mktemp -d "${TMPDIR:-/tmp}/propeml_rviz.XXXXXX")
PIDS=()  # process-group leaders (setsid), stopped in reverse order

elapsed() { python3 -c "import sys; print('%.1f' % (float(sys.argv[2]) - float(sys.argv[1])))" "$T0" "$(date +%s.%N)"; }
log() { echo "rviz_screenshot [$(elapsed) s]: $*"; }

cleanup() {
  local rc=$? i
  trap - EXIT INT TERM
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do propeml_stop_group "${PIDS[i]}"; done
  roscore_stop
  if [[ ${PROPEML_KEEP_TMP:-0} == 1 ]]; then echo "rviz_screenshot: temp dir kept: $TMP" >&2; else rm -rf "$TMP"; fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

fail() {  # fail REASON [LOG...]: print the reason and the logs' tails, exit 1
  local reason=$1 f
  shift
  echo "rviz_screenshot: FAILED: $reason" >&2
  for f in "$@"; do
    [[ -s $f ]] && { echo "--- tail of $(basename "$f")" >&2; tail -n 25 "$f" >&2; }
  done
  exit 1
}
start() {  # start LOG CMD...: run CMD in its own session (process group) in the background
  local logf=$1
  shift
  setsid "$@" >"$logf" 2>&1 </dev/null &
  LAST_PID=$!
  PIDS+=("$LAST_PID")
}
# wait_for WHAT SECONDS CMD...: poll CMD every 0.5 s until it succeeds
wait_for() {
  local what=$1 secs=$2 deadline
  shift 2
  deadline=$(($(date +%s) + secs))
  until "$@"; do
    (($(date +%s) < deadline)) || return 1
    sleep 0.5
  done
}
alive() { kill -0 "$1" 2>/dev/null; }

# --- ROS: a private master ----------------------------------------------------
set +u
# shellcheck disable=SC1091
source "$BUILD_DIR/devel/setup.bash"
set -u
unset ROS_NAMESPACE
export ROS_HOME=$TMP/ros_home
mkdir -p "$ROS_HOME"
log "roscore on port $PORT, ROS_HOME $ROS_HOME"
PROPEML_ROSCORE_WAIT_S=$TIMEOUT_S roscore_start "$PORT" "$TMP/roscore.log"
rosparam set /use_sim_time true

# --- the mission as a bag, the node's parameters -----------------------------
log "mission_to_bag $(basename "$MISSION") (90 s)"
"$BUILD_DIR/devel/lib/propeml/mission_to_bag" "$MISSION" "$TMP/urban.bag" --duration-s 90 \
  --params "$TMP/robots.yaml" >"$TMP/mission_to_bag.log" 2>&1 ||
  fail "mission_to_bag failed" "$TMP/mission_to_bag.log"
# config/propeml.yaml with a faster signal-map refresh (only existing keys may be overridden)
sed -E 's/^(  refresh_period_s:) *[0-9.eE+-]+/\1 2.0/' "$ROOT/config/propeml.yaml" >"$TMP/propeml.yaml"
grep -qE '^  refresh_period_s: 2\.0' "$TMP/propeml.yaml" ||
  log "warning: signal_map.refresh_period_s not found in config/propeml.yaml, its default is kept"

# --- the node -------------------------------------------------------------------
log "roslaunch propeml propeml.launch"
start "$TMP/roslaunch.log" roslaunch propeml propeml.launch config:="$TMP/propeml.yaml" \
  robots_config:="$TMP/robots.yaml" output:=log
LAUNCH_PID=$LAST_PID
node_logs() { echo "$TMP/roslaunch.log"; find "$ROS_HOME/log" -name 'propeml-*.log' 2>/dev/null | head -n 3; }
node_subscribed() {
  alive "$LAUNCH_PID" || fail "roslaunch exited" $(node_logs)
  python3 - "$ROS_MASTER_URI" <<'PY' 2>/dev/null
import sys, xmlrpc.client
code, _, (pubs, subs, srvs) = xmlrpc.client.ServerProxy(sys.argv[1]).getSystemState('/rviz_screenshot')
subs = {t: n for t, n in subs}
need = ['/tf', '/rss', '/relays', '/robot1/points', '/robot2/points', '/clock']
sys.exit(0 if all('/propeml' in subs.get(t, []) for t in need) else 1)
PY
}
wait_for "the node" "$TIMEOUT_S" node_subscribed || fail "propeml_node did not subscribe in $TIMEOUT_S s" $(node_logs)

# the first signal map markers, seen by a background echo
start "$TMP/markers_echo.txt" rostopic echo -n1 "/propeml/signal_map_markers/markers[0]/ns"
ECHO_PID=$LAST_PID

# --- play -------------------------------------------------------------------------
log "rosbag play --clock -r 4 (22.5 s)"
start "$TMP/rosbag.log" rosbag play --clock -r 4 --wait-for-subscribers -q "$TMP/urban.bag"
BAG_PID=$LAST_PID
markers_seen() {
  alive "$LAUNCH_PID" || fail "roslaunch exited" $(node_logs)
  grep -qE 'rss_link|rss_no_link|legend|radios' "$TMP/markers_echo.txt"
}
wait_for "the signal map" "$TIMEOUT_S" markers_seen ||
  fail "no /propeml/signal_map_markers in $TIMEOUT_S s" "$TMP/markers_echo.txt" "$TMP/rosbag.log" $(node_logs)
log "first /propeml/signal_map_markers published"

# --- rviz on a private X server (started while the bag plays: it sees the robots' tf) ---
mkdir -p "$TMP/home"
start "$TMP/xvfb.log" Xvfb -displayfd 3 -screen 0 1280x900x24 -nolisten tcp 3>"$TMP/display"
XVFB_PID=$LAST_PID
display_ready() {
  alive "$XVFB_PID" || fail "Xvfb exited" "$TMP/xvfb.log"
  [[ $(wc -l <"$TMP/display") -ge 1 ]] && grep -qE '^[0-9]+$' "$TMP/display"  # a whole line
}
wait_for "Xvfb" 30 display_ready || fail "Xvfb gave no display in 30 s" "$TMP/xvfb.log"
export DISPLAY=:$(head -n 1 "$TMP/display")
log "Xvfb on $DISPLAY; rviz -d $RVIZ_CONFIG"
start "$TMP/rviz.log" env HOME="$TMP/home" LIBGL_ALWAYS_SOFTWARE=1 rviz -d "$RVIZ_CONFIG"
RVIZ_PID=$LAST_PID

bag_done() { ! alive "$BAG_PID"; }
wait_for "the bag" "$TIMEOUT_S" bag_done || fail "rosbag play did not end in $TIMEOUT_S s" "$TMP/rosbag.log"
BAG_RC=0
wait "$BAG_PID" || BAG_RC=$?
((BAG_RC == 0)) || fail "rosbag play exited with $BAG_RC" "$TMP/rosbag.log"
log "bag played"

# --- the screenshot -------------------------------------------------------------------
# coloured.py PNG STEP R G B: prints "N h0 .. h5 BOX": the strongly saturated pixels (and per hue
# sector red yellow green cyan blue magenta) inside the 3D view, found as the bounding box of the
# pixels of the view's background colour R G B (the Qt panels around it have icons in colour);
# every STEP-th pixel in both directions. Standard library only.
BG=$(sed -nE 's/^ *Background Color: *([0-9]+); *([0-9]+); *([0-9]+) *$/\1 \2 \3/p' "$RVIZ_CONFIG" | head -n 1)
[[ -n $BG ]] || fail "no Global Options / Background Color in $RVIZ_CONFIG"
cat >"$TMP/coloured.py" <<'PY'
import struct, sys, zlib

def read_png(path):
    data = open(path, 'rb').read()
    if data[:8] != b'\x89PNG\r\n\x1a\n':
        raise ValueError('not a PNG')
    pos, idat, plte = 8, [], None
    while pos < len(data):
        n, kind = struct.unpack('>I4s', data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b'IHDR':
            w, h, depth, ctype, _, _, interlace = struct.unpack('>IIBBBBB', body)
        elif kind == b'PLTE':
            plte = body
        elif kind == b'IDAT':
            idat.append(body)
        elif kind == b'IEND':
            break
    if depth != 8 or interlace != 0 or ctype not in (0, 2, 3, 4, 6):
        raise ValueError('unsupported PNG (depth %d, colour type %d, interlace %d)' % (depth, ctype, interlace))
    bpp = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
    raw = zlib.decompress(b''.join(idat))
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        if f == 1:
            for i in range(bpp, stride):
                line[i] = (line[i] + line[i - bpp]) & 255
        elif f == 2:
            line = bytearray((a + b) & 255 for a, b in zip(line, prev))
        elif f == 3:
            for i in range(stride):
                left = line[i - bpp] if i >= bpp else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 255
        elif f == 4:
            for i in range(stride):
                a = line[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        elif f != 0:
            raise ValueError('bad filter %d' % f)
        rows.append(line)
        prev = line
    return w, h, ctype, plte, rows

def rgb_rows(w, ctype, plte, rows, step):
    for line in rows[::step]:
        if ctype == 2:
            yield zip(line[0::3 * step], line[1::3 * step], line[2::3 * step])
        elif ctype == 6:
            yield zip(line[0::4 * step], line[1::4 * step], line[2::4 * step])
        elif ctype == 3:
            yield ((plte[3 * i], plte[3 * i + 1], plte[3 * i + 2]) for i in line[::step])
        else:  # grey: never coloured
            yield iter(())

w, h, ctype, plte, rows = read_png(sys.argv[1])
step = int(sys.argv[2])
bg = tuple(int(v) for v in sys.argv[3:6])
pixels = [list(row) for row in rgb_rows(w, ctype, plte, rows, step)]
x0 = y0 = 1 << 30
x1 = y1 = -1
for y, row in enumerate(pixels):
    xs = [x for x, p in enumerate(row) if p == bg]
    if xs:
        x0, x1, y0, y1 = min(x0, xs[0]), max(x1, xs[-1]), min(y0, y), max(y1, y)
n, hues = 0, [0] * 6
for row in pixels[y0:y1 + 1]:
    for r, g, b in row[x0:x1 + 1]:
        mx, mn = max(r, g, b), min(r, g, b)
        if mx - mn >= 60 and mx >= 90:  # strongly saturated, not dark
            n += 1
            d = mx - mn
            hue = ((g - b) / d) % 6 if mx == r else (b - r) / d + 2 if mx == g else (r - g) / d + 4
            hues[int(hue + 0.5) % 6] += 1
box = '%dx%d+%d+%d' % ((x1 - x0 + 1) * step, (y1 - y0 + 1) * step, x0 * step, y0 * step) if x1 >= 0 else 'none'
print(n * step * step, *[x * step * step for x in hues], box)
PY

shot() { import -window root -quality 10 "$1" 2>>"$TMP/import.log"; }  # zlib level 1, no PNG filter
PREV=-1
COUNT=0
rviz_drawn() {
  alive "$RVIZ_PID" || fail "rviz exited" "$TMP/rviz.log"
  shot "$TMP/poll.png" || return 1
  # shellcheck disable=SC2086
  COUNT=$(python3 "$TMP/coloured.py" "$TMP/poll.png" 2 $BG | cut -d' ' -f1) || return 1
  # drawn: enough coloured pixels, within 1 % of the previous poll's count (the view has settled)
  local prev=$PREV
  PREV=$COUNT
  ((COUNT >= MIN_PIXELS && 100 * (COUNT - prev) <= COUNT && 100 * (prev - COUNT) <= COUNT))
}
wait_for "rviz" "$TIMEOUT_S" rviz_drawn ||
  fail "rviz did not draw the signal map in $TIMEOUT_S s ($COUNT coloured pixels, need $MIN_PIXELS)" "$TMP/rviz.log"
shot "$TMP/final.png" || fail "import -window root failed" "$TMP/import.log"
cp "$TMP/final.png" "$OUT"
# shellcheck disable=SC2086
read -r N RED YELLOW GREEN CYAN BLUE MAGENTA BOX < <(python3 "$TMP/coloured.py" "$OUT" 1 $BG) ||
  fail "$OUT could not be read back"
if grep -qE '\[ERROR\]|Could not load' "$TMP/rviz.log"; then
  grep -E '\[ERROR\]|Could not load' "$TMP/rviz.log" | head -n 10 >&2
  fail "rviz reported errors (above; a display of rviz/propeml.rviz it could not load or feed)" "$TMP/rviz.log"
fi
[[ $BOX != none ]] || fail "$OUT shows no 3D view (no pixel of its background colour $BG)" "$TMP/rviz.log"
((N >= MIN_PIXELS)) || fail "$OUT has $N coloured pixels in its 3D view, fewer than $MIN_PIXELS" "$TMP/rviz.log"
log "3D view $BOX; coloured pixels in it: red $RED, yellow $YELLOW, green $GREEN, cyan $CYAN, blue $BLUE, magenta $MAGENTA"
echo "rviz screenshot $OUT: $N coloured pixels"
