#!/bin/sh
# `craneassist serve` as a process (registered in tests/CMakeLists.txt).
#
#   serve_process_test.sh sigterm    CRANEASSIST REPO_ROOT WORK_DIR
#     starts `serve --sim --port 0` (any free port), waits for "listening on" on stderr, sends
#     SIGTERM, and expects exit code 0 within 20 s with the shutdown in the log.
#   serve_process_test.sh bad_config CRANEASSIST REPO_ROOT WORK_DIR
#     writes server.json with "port": "x" into WORK_DIR and expects
#     `serve --config` to exit non-zero with a message naming server.port.
#   serve_process_test.sh control_period CRANEASSIST REPO_ROOT WORK_DIR
#     server.json with rates.control_hz 20 against mpc.json's 0.1 s step: exit code 2 with
#     a message naming both (the navigator's timers count cycles of that step).
#   serve_process_test.sh config_check CRANEASSIST REPO_ROOT WORK_DIR
#     `config check` prints the shipped configuration resolved (exit 0), and names the file
#     and the field of a broken mpc.json and of a check across files (exit 2).
#   serve_process_test.sh token_add  CRANEASSIST REPO_ROOT WORK_DIR
#     `token add` prints a new token once, writes only its hash (with the label) and keeps
#     the file's permissions; a wrong role or a broken file leaves the file as it was.
#   serve_process_test.sh tls        CRANEASSIST REPO_ROOT WORK_DIR
#     deploy/make-cert.sh's files; a key that is not the certificate's stops serve (exit 2),
#     plain HTTP on a non-loopback bind_address is refused by config check.
#   serve_process_test.sh scenario_record CRANEASSIST REPO_ROOT WORK_DIR
#     `scenario --record FILE.mcap` on a shipped fault scenario: the same result as without
#     it (but for the timings), and a file that @mcap/core reads indexed and streamed
#     (web/test/mcap_read.mjs) with every channel holding messages that carry their
#     schemas' required fields; skipped (77) without node or web/node_modules/@mcap/core.
#   serve_process_test.sh no_can     CRANEASSIST REPO_ROOT WORK_DIR
#     the crane backend on a CAN interface that exists nowhere ("nosuchcan7", from a copy of
#     can.json in WORK_DIR): exit code 2 with a message naming the interface and the errno.
set -u

mode=$1
cli=$2
root=$3
work=$4
mkdir -p "$work"

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

config_dir="$root/deploy/config"

# shipped_server_config OUT SED_EXPRESSION...: the shipped server.json edited by the
# expressions, its relative paths made absolute so that nothing else changes.
shipped_server_config() {
  target=$1
  shift
  for expression in "$@"; do set -- "$@" -e "$expression"; shift; done
  sed "$@" -e "s|\"\\([a-z_]*\\.json\\)\"|\"$config_dir/\\1\"|g" -e "s|\"\\.\\./|\"$config_dir/../|g" \
      "$config_dir/server.json" > "$target"
}

case "$mode" in
sigterm)
  log="$work/serve_sigterm.stderr"
  : > "$log"
  # --port 0: any free port; the log names the one bound.
  rm -f "$work"/sigterm_blackbox.db*
  "$cli" serve --sim --port 0 --blackbox "$work/sigterm_blackbox.db" 2> "$log" > "$work/serve_sigterm.stdout" &
  pid=$!
  # Listening within 60 s (the service loads the crane, the MPC and the first scans).
  waited=0
  while ! grep -q "listening on" "$log"; do
    if ! kill -0 "$pid" 2>/dev/null; then
      cat "$log" >&2
      fail "serve exited before listening"
    fi
    if [ $waited -ge 600 ]; then
      kill -KILL "$pid" 2>/dev/null
      cat "$log" >&2
      fail "no 'listening on' within 60 s"
    fi
    sleep 0.1
    waited=$((waited + 1))
  done
  port=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9][0-9]*\).*/\1/p' "$log" | head -1)
  [ -n "$port" ] && [ "$port" -gt 0 ] || { cat "$log" >&2; fail "the log does not name the bound port"; }
  sleep 1
  kill -TERM "$pid"
  # Exit within 20 s.
  waited=0
  while kill -0 "$pid" 2>/dev/null; do
    if [ $waited -ge 200 ]; then
      kill -KILL "$pid" 2>/dev/null
      cat "$log" >&2
      fail "still running 20 s after SIGTERM"
    fi
    sleep 0.1
    waited=$((waited + 1))
  done
  wait "$pid"
  code=$?
  [ "$code" -eq 0 ] || { cat "$log" >&2; fail "exit code $code after SIGTERM, expected 0"; }
  grep -q "SIGTERM" "$log" || { cat "$log" >&2; fail "the log does not mention SIGTERM"; }
  grep -qi "shut" "$log" || { cat "$log" >&2; fail "the log does not mention the shutdown"; }
  grep -q "stored in plain text (the simulation's demo tokens)" "$log" || { cat "$log" >&2; fail "no warning about the plain demo tokens"; }
  # The black box holds the start and the shutdown; `log` reads it in each of its forms.
  "$cli" log --path "$work/sigterm_blackbox.db" --kind start --json > "$work/sigterm_log.json" 2>/dev/null || fail "log --json failed"
  grep -q '"config_sha256"' "$work/sigterm_log.json" || fail "the start record has no configuration hash"
  "$cli" log --path "$work/sigterm_blackbox.db" --csv 2>/dev/null | head -1 | grep -q "^id,utc,service_time,kind" || fail "log --csv has no header"
  "$cli" log --path "$work/sigterm_blackbox.db" --since 10m 2>/dev/null | grep -q "shutdown" || fail "no shutdown record in the last 10 minutes"
  "$cli" log --path "$work/sigterm_blackbox.db" --since yesterday > /dev/null 2>&1 && fail "log accepted --since yesterday"
  echo "serve: listening on $port, SIGTERM, exit 0 after $((waited / 10)).$((waited % 10)) s"
  ;;
bad_config)
  broken="$work/server_bad_port.json"
  shipped_server_config "$broken" 's|"port": 8080|"port": "x"|'
  grep -q '"port": "x"' "$broken" || fail "could not write the broken config"
  out="$work/serve_bad_config.out"
  timeout 20 "$cli" serve --config "$broken" > "$out" 2>&1
  code=$?
  [ "$code" -ne 0 ] || { cat "$out" >&2; fail "exit code 0 for a config with \"port\": \"x\""; }
  [ "$code" -ne 124 ] || { cat "$out" >&2; fail "serve did not exit within 20 s on a broken config"; }
  grep -q "server\.port" "$out" || { cat "$out" >&2; fail "the message does not name server.port"; }
  echo "serve --config (port \"x\"): exit $code: $(grep "server\.port" "$out" | head -1)"
  ;;
control_period)
  broken="$work/server_control_hz.json"
  shipped_server_config "$broken" 's|"control_hz": 10|"control_hz": 20|'
  grep -q '"control_hz": 20' "$broken" || fail "could not write the config"
  out="$work/serve_control_hz.out"
  timeout 20 "$cli" serve --config "$broken" --port 0 > "$out" 2>&1
  code=$?
  [ "$code" -eq 2 ] || { cat "$out" >&2; fail "exit code $code for control_hz 20 against a 0.1 s MPC step, expected 2"; }
  grep -q "server.rates.control_hz (20 Hz) must be 1 / .*mpc.json's horizon.step (0.1 s)" "$out" ||
    { cat "$out" >&2; fail "the message does not name both settings"; }
  echo "serve with control_hz 20: exit 2: $(grep "control_hz" "$out" | head -1)"
  ;;
no_can)
  can="$work/can_nosuchcan.json"
  config="$work/server_no_can.json"
  mkdir -p "$work/replay_empty"
  sed -e 's|"interface": "can0"|"interface": "nosuchcan7"|' "$config_dir/can.json" > "$can"
  grep -q '"nosuchcan7"' "$can" || fail "could not write the CAN map"
  # The shipped config on the crane backend with the map above.
  shipped_server_config "$config" 's|"kind": "sim"|"kind": "crane"|' \
      "s|\"can_config\": \"can.json\"|\"can_config\": \"$can\"|" \
      "s|\"replay_dir\": \"[^\"]*\"|\"replay_dir\": \"$work/replay_empty\"|"
  grep -q '"kind": "crane"' "$config" && grep -q "$can" "$config" || { cat "$config" >&2; fail "could not write the config"; }
  out="$work/serve_no_can.out"
  timeout 60 "$cli" serve --config "$config" --port 0 > "$out" 2>&1
  code=$?
  [ "$code" -eq 2 ] || { cat "$out" >&2; fail "exit code $code for a CAN interface that cannot be opened, expected 2"; }
  grep -q "cannot open CAN interface 'nosuchcan7'" "$out" || { cat "$out" >&2; fail "the message does not name the interface"; }
  grep -q "(errno [0-9]" "$out" || { cat "$out" >&2; fail "the message does not give the errno"; }
  echo "serve on the crane backend without CAN: exit 2: $(grep "nosuchcan7" "$out" | head -1)"
  ;;
config_check)
  out="$work/config_check.out"
  "$cli" config check "$config_dir/server.json" > "$out" 2>&1
  code=$?
  [ "$code" -eq 0 ] || { cat "$out" >&2; fail "config check of the shipped server.json: exit $code, expected 0"; }
  for key in '"files"' 'config/mpc.json"' 'config/navigator.json"' 'config/perception.json"' 'config/crane.json"' '"control_hz": 10' \
             '"step_s": 0.1' '"lidar_mounts_enabled"' '"start_q"' '"foxglove": {' '"fleet": {'; do
    grep -q "$key" "$out" || { cat "$out" >&2; fail "config check does not print $key"; }
  done
  # A field broken in a file that server.json names: exit 2, the file and the field named.
  mpc="$work/mpc_bad_step.json"
  sed -e 's|"step": 0.1|"step": -0.1|' "$config_dir/mpc.json" > "$mpc"
  broken="$work/server_bad_mpc.json"
  shipped_server_config "$broken" "s|\"mpc\": \"mpc.json\"|\"mpc\": \"$mpc\"|"
  grep -q "$mpc" "$broken" || fail "could not write the config"
  "$cli" config check "$broken" > "$out" 2>&1
  code=$?
  [ "$code" -eq 2 ] || { cat "$out" >&2; fail "config check with a negative MPC step: exit $code, expected 2"; }
  grep -q "mpc_bad_step.json: mpc.horizon.step" "$out" || { cat "$out" >&2; fail "the message does not name the file and the field"; }
  echo "config check with a broken mpc.json: exit 2: $(head -1 "$out")"
  # Across files: map_stale_s shorter than two LiDAR frames.
  nav="$work/navigator_short_stale.json"
  sed -e 's|"map_stale_s": [0-9.]*|"map_stale_s": 0.15|' "$config_dir/navigator.json" > "$nav"
  grep -q '"map_stale_s": 0.15' "$nav" || fail "could not write the navigator config"
  shipped_server_config "$broken" "s|\"navigator\": \"navigator.json\"|\"navigator\": \"$nav\"|"
  "$cli" config check "$broken" > "$out" 2>&1
  code=$?
  [ "$code" -eq 2 ] || { cat "$out" >&2; fail "config check with map_stale_s 0.15: exit $code, expected 2"; }
  grep -q "navigator_short_stale.json: navigator.map_stale_s (0.15.* s) must be at least two LiDAR frame periods" "$out" ||
    { cat "$out" >&2; fail "the message does not name the check across files"; }
  echo "config check with map_stale_s 0.15: exit 2: $(head -1 "$out")"
  ;;
token_add)
  # A new viewer token: printed once on stdout, only its hash in the file, which still loads
  # and now holds one viewer token more; a wrong role and a broken file change nothing.
  cfg="$work/server_token_add.json"
  shipped_server_config "$cfg"
  chmod 600 "$cfg"
  before=$("$cli" config check "$cfg" --sim | sed -n 's/.*"viewer_tokens": \([0-9]*\).*/\1/p')
  token=$("$cli" token add --role viewer --config "$cfg" --label "ctest office" 2> "$work/token_add.stderr")
  code=$?
  [ "$code" -eq 0 ] || { cat "$work/token_add.stderr" >&2; fail "token add: exit $code"; }
  [ ${#token} -eq 43 ] || fail "token add printed '$token', not a 43-character token"
  grep -q -- "$token" "$cfg" && fail "the token itself was written into the file"
  grep -q '"label": "ctest office"' "$cfg" || fail "the label is not beside the hash"
  grep -q "shown this once" "$work/token_add.stderr" || fail "token add does not say the token is shown once"
  after=$("$cli" config check "$cfg" --sim | sed -n 's/.*"viewer_tokens": \([0-9]*\).*/\1/p')
  [ "$after" -eq $((before + 1)) ] || fail "viewer tokens $before before, $after after"
  [ "$(stat -c %a "$cfg")" = "600" ] || fail "the file's permissions changed to $(stat -c %a "$cfg")"
  cp "$cfg" "$work/token_add_copy.json"
  "$cli" token add --role admin --config "$cfg" > /dev/null 2>&1 && fail "token add accepted --role admin"
  cmp -s "$cfg" "$work/token_add_copy.json" || fail "a refused role changed the file"
  broken="$work/server_token_broken.json"
  shipped_server_config "$broken" 's|"port": 8080|"port": "x"|'
  cp "$broken" "$work/token_broken_copy.json"
  out=$("$cli" token add --role viewer --config "$broken" 2>&1) && fail "token add wrote into a broken file"
  echo "$out" | grep -q "server.port" || fail "token add on a broken file does not name the field: $out"
  cmp -s "$broken" "$work/token_broken_copy.json" || fail "token add changed a broken file"
  echo "token add: a 43-character token printed, its hash and label written, viewer tokens $before -> $after"
  ;;
tls)
  # deploy/make-cert.sh's certificate and key: serve answers /health over HTTPS (the
  # browser-facing fingerprint printed), refuses a key that is not the certificate's
  # (exit 2 naming server.tls.private_key), and off loopback refuses to serve plain HTTP.
  "$root/deploy/make-cert.sh" --out "$work/tls_a" --name 127.0.0.1 --days 2 > "$work/make_cert.out" 2>&1 ||
    { cat "$work/make_cert.out" >&2; fail "make-cert.sh failed"; }
  grep -q "SHA256 Fingerprint\|sha256 Fingerprint" "$work/make_cert.out" || fail "make-cert.sh printed no fingerprint"
  [ "$(stat -c %a "$work/tls_a/craneassist.key")" = "600" ] || fail "the key is not 0600"
  "$root/deploy/make-cert.sh" --out "$work/tls_b" --name 127.0.0.1 --days 2 > /dev/null 2>&1 || fail "make-cert.sh failed"
  cfg="$work/server_tls_bad_key.json"
  shipped_server_config "$cfg" "s|\"web_root\"|\"tls\": {\"certificate\": \"$work/tls_a/craneassist.crt\", \"private_key\": \"$work/tls_b/craneassist.key\"}, \"web_root\"|"
  out="$work/serve_tls_bad_key.out"
  timeout 60 "$cli" serve --config "$cfg" --sim --port 0 > "$out" 2>&1
  code=$?
  [ "$code" -eq 2 ] || { cat "$out" >&2; fail "serve with a foreign key: exit $code, expected 2"; }
  grep -q "server.tls.private_key: .*\(is not the key of\|key values mismatch\)" "$out" || { cat "$out" >&2; fail "the message does not name the key"; }
  cfg="$work/server_open_plain.json"
  shipped_server_config "$cfg" 's|"bind_address": "127.0.0.1"|"bind_address": "0.0.0.0"|'
  "$cli" config check "$cfg" > "$out" 2>&1 && fail "config check accepted plain HTTP on 0.0.0.0"
  grep -q "server.tls: missing: plain HTTP is allowed only on a loopback" "$out" || { cat "$out" >&2; fail "no word on plain HTTP"; }
  echo "tls: make-cert.sh key 0600 with its fingerprint; a foreign key: exit 2; plain HTTP on 0.0.0.0 refused"
  ;;
scenario_record)
  command -v node >/dev/null && test -d "$root/web/node_modules/@mcap/core" || { echo "node or web/node_modules/@mcap/core missing: skipped"; exit 77; }
  scenario="$root/deploy/scenarios/fault_can_bus_off.json"
  mcap="$work/scenario_record.mcap"
  rm -f "$mcap"
  "$cli" scenario "$scenario" > "$work/scenario_plain.json" 2> /dev/null || fail "the scenario without --record"
  "$cli" scenario "$scenario" --record "$mcap" > "$work/scenario_recorded.json" 2> "$work/scenario_record.stderr" ||
    fail "the scenario with --record: $(tail -3 "$work/scenario_record.stderr")"
  grep -q "recorded [0-9]* messages into $mcap" "$work/scenario_record.stderr" || fail "no recording summary on stderr"
  grep -q ", 0 dropped)" "$work/scenario_record.stderr" || fail "messages dropped: $(grep recorded "$work/scenario_record.stderr")"
  node "$root/web/test/mcap_read.mjs" "$mcap" > "$work/scenario_record.report.json" || fail "@mcap/core cannot read $mcap"
  node -e '
    const fs = require("fs");
    const [plainFile, recordedFile, reportFile] = process.argv.slice(1);
    const strip = (r) => { delete r.wall_time; if (r.mpc) for (const k of Object.keys(r.mpc)) if (/_ms/.test(k)) delete r.mpc[k]; return JSON.stringify(r); };
    const plain = JSON.parse(fs.readFileSync(plainFile)), recorded = JSON.parse(fs.readFileSync(recordedFile));
    if (strip(plain) !== strip(recorded)) { console.error("the recording changed the result:\n" + strip(plain) + "\n" + strip(recorded)); process.exit(1); }
    const report = JSON.parse(fs.readFileSync(reportFile));
    const want = { "/joint_states": "craneassist.JointState", "/status": "craneassist.status", "/events": "craneassist.event",
      "/commands": "craneassist.Command", "/horizon": "craneassist.horizon", "/reference": "craneassist.reference",
      "/lidar/points": "foxglove.PointCloud", "/edf_slice": "foxglove.Grid" };
    for (const [topic, schema] of Object.entries(want)) {
      const c = report.channels[topic];
      if (!c || c.schema !== schema || !(c.messages > 0)) { console.error(`${topic}: ${JSON.stringify(c && { schema: c.schema, messages: c.messages })}, want ${schema} with messages`); process.exit(1); }
    }
    const ch = report.channels;
    // One status, joint state and horizon per control period of 0.1 s over the 9 s run.
    for (const t of ["/status", "/joint_states", "/horizon"]) if (ch[t].messages !== 90) { console.error(`${t}: ${ch[t].messages} messages, want 90`); process.exit(1); }
    if (ch["/status"].first.state !== "idle" || ch["/joint_states"].first.name.length !== 7) { console.error("first status or joint state wrong"); process.exit(1); }
    if (!report.indexed) { console.error("not indexed"); process.exit(1); }
    const stop = recorded.stop_reason && recorded.stop_reason.code;
    console.log(`recorded ${report.messages} messages; outcome ${recorded.outcome} ${stop || ""}`);
  ' "$work/scenario_plain.json" "$work/scenario_recorded.json" "$work/scenario_record.report.json" || fail "recording check"
  ;;
*)
  fail "unknown mode '$mode'"
  ;;
esac
