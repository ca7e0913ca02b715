#!/usr/bin/env bash
# Drives `hatp plan --belief-aware` and `hatp check` on the belief examples as a user would.
set -u
HATP=$1
SRC=$2
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
fail=0
check() {  # description, expected exit code, actual exit code
  if [ "$2" != "$3" ]; then echo "FAIL: $1 (exit $3, expected $2)"; fail=1; else echo "ok: $1"; fi
}
contains() {  # description, file, text
  if grep -qF -- "$3" "$2"; then echo "ok: $1"; else echo "FAIL: $1: '$3' not in output:"; cat "$2"; fail=1; fi
}
lacks() {  # description, file, text
  if grep -qF -- "$3" "$2"; then echo "FAIL: $1: '$3' in output:"; cat "$2"; fail=1; else echo "ok: $1"; fi
}
E="$SRC/examples/beliefs"
G='SallyAnne(SALLY, ROBOT, MARBLE, BOX)'

"$HATP" plan "$E/sally_anne.hatp" -g "$G" --belief-aware > "$TMP/text" 2>&1; check "belief-aware plan" 0 $?
contains "the robot tells Sally" "$TMP/text" "Tell(ROBOT, SALLY, MARBLE)"
contains "the sync action is listed" "$TMP/text" "belief sync actions: 3"
contains "the false belief is shown" "$TMP/text" "SALLY believes MARBLE.on = BASKET (is BOX), needed by action 4, told by action 3"

"$HATP" plan "$E/sally_anne.hatp" -g "$G" --belief-aware --json > "$TMP/plan.json"; check "belief-aware JSON" 0 $?
contains "JSON marks the sync action" "$TMP/plan.json" '"belief_sync": true'
contains "JSON has the beliefs object" "$TMP/plan.json" '"sync_actions": ['
"$HATP" verify "$E/sally_anne.hatp" --plan "$TMP/plan.json" > "$TMP/verify" 2>&1; check "verify accepts a plan with an inserted inform" 0 $?
contains "verify counts the inserted action" "$TMP/verify" "valid: 5 actions"
python3 -c "import json,sys; p=json.load(open(sys.argv[1])); [a.pop('inserted',None) for a in p['actions']]; json.dump(p,open(sys.argv[2],'w'))" "$TMP/plan.json" "$TMP/noinsert.json"
"$HATP" verify "$E/sally_anne.hatp" --plan "$TMP/noinsert.json" > "$TMP/verify2" 2>&1; check "verify rejects the inform when it is not marked inserted" 1 $?

"$HATP" plan "$E/sally_anne.hatp" -g "$G" > "$TMP/plain" 2>&1; check "plan without beliefs" 0 $?
lacks "no Tell without belief tracking" "$TMP/plain" "Tell("

"$HATP" plan "$E/sally_anne.hatp" -g "$G" --belief-aware -f waitCost=1 > "$TMP/wait" 2>&1; check "cheap waiting" 0 $?
contains "the robot waits instead" "$TMP/wait" "WaitFor(ROBOT, SALLY)"
lacks "and tells nothing" "$TMP/wait" "Tell("

"$HATP" plan "$E/cubes.hatp" -s "$E/cubes_2_opaque.hatp" -g 'Session(H1, C1)' --belief-aware > "$TMP/cubes" 2>&1
check "cube stacking" 0 $?
contains "the robot tells where the hidden cube is" "$TMP/cubes" "Tell(R1, H1, C2)"

"$HATP" plan "$SRC/examples/dwr/dwr.hatp" -s "$SRC/examples/dwr/problem.hatp" -g 'Transport(C1,P21)' --belief-aware > "$TMP/dwr" 2>&1
check "belief-aware needs an observability block" 1 $?
contains "and says so" "$TMP/dwr" "has no 'observability' block"

{ cat "$E/boxes.hatp"; printf 'observability {\n  agents { Nobody; };\n}\n'; } > "$TMP/bad.hatp"
"$HATP" check "$TMP/bad.hatp" -s "$E/boxes_opaque.hatp" > "$TMP/bad" 2>&1; check "check rejects a bad observability block" 1 $?
contains "naming the place" "$TMP/bad" "bad.hatp:72:12: error: unknown agent or type 'Nobody'"

exit $fail
