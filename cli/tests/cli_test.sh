#!/usr/bin/env bash
# Drives the hatp binary as a user would: exit codes, listings, JSON, verify.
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
D="$SRC/examples/dwr/dwr.hatp"; P="$SRC/examples/dwr/problem.hatp"

"$HATP" demo > "$TMP/demo" 2>&1; check "demo plans DWR" 0 $?
contains "demo lists the plan cost" "$TMP/demo" "cost: 21"
contains "demo is optimal" "$TMP/demo" "status: optimal"

"$HATP" check "$D" -s "$P" > "$TMP/check" 2>&1; check "check accepts DWR" 0 $?

"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' --json > "$TMP/plan.json"; check "plan --json" 0 $?
contains "JSON has status" "$TMP/plan.json" '"status": "optimal"'
contains "JSON has agents" "$TMP/plan.json" '"agents"'
"$HATP" verify "$D" -s "$P" --plan "$TMP/plan.json" > "$TMP/verify"; check "verify accepts the plan" 0 $?
contains "verify counts actions" "$TMP/verify" "valid: 11 actions, cost 21"

sed 's/"P21"/"P22"/' "$TMP/plan.json" > "$TMP/bad.json"
"$HATP" verify "$D" -s "$P" --plan "$TMP/bad.json" > "$TMP/verify2"; check "verify rejects a tampered plan" 1 $?
contains "verify says why" "$TMP/verify2" "invalid:"

"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21)' --mode first > "$TMP/first"; check "mode first" 0 $?
contains "mode first status" "$TMP/first" "status: first"

"$HATP" plan "$D" -s "$P" -g 'Transport(C1,NOPE)' > "$TMP/badgoal" 2>&1; check "unknown entity in goal" 2 $?
contains "goal diagnostic" "$TMP/badgoal" "goal:1:14: error: unknown entity 'NOPE'"

printf 'factdatabase { define entityType A }\n' > "$TMP/broken.hatp"
"$HATP" check "$TMP/broken.hatp" > "$TMP/broken" 2>&1; check "check rejects a broken domain" 1 $?
contains "diagnostic names the place" "$TMP/broken" "broken.hatp:1:36: error: expected ';'"

"$HATP" check /nonexistent.hatp > "$TMP/missing" 2>&1; check "missing file" 2 $?

"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' -f costToMove=0 > "$TMP/free"; check "--function override" 0 $?
contains "--function changes the cost" "$TMP/free" "cost: 12"
# The team view and the social rules (the clean-table domain declares a hard PutDownForHuman).
CD="$SRC/examples/cleantable/cleantable.hatp"; CP="$SRC/examples/cleantable/problem.hatp"
"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' > "$TMP/streams"; check "text plan" 0 $?
contains "text shows R1's stream" "$TMP/streams" "  R1: 1 2 3 5 7 8 9"
contains "text shows the makespan" "$TMP/streams" "streams (makespan 19)"
"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' --format dot > "$TMP/plan.dot"; check "--format dot" 0 $?
contains "dot has a cluster per agent" "$TMP/plan.dot" 'label="K2";'
"$HATP" plan "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' --format svg > "$TMP/plan.svg" 2>/dev/null; check "--format svg" 0 $?
contains "svg is an SVG document" "$TMP/plan.svg" '<svg xmlns="http://www.w3.org/2000/svg"'
contains "svg has R1's lane" "$TMP/plan.svg" 'font-weight="bold">R1</text>'
"$HATP" plan "$CD" -s "$CP" -g 'CleanTable(TABLE1)' > "$TMP/rules"; check "rules on by default" 0 $?
contains "the hard rule makes the handover win" "$TMP/rules" "GiveObject(PR2, BOOK1, HUMAN1)"
contains "cost with the rule" "$TMP/rules" "cost: 15"
contains "the rule's report" "$TMP/rules" "PutDownForHuman (undesirable_sequence, hard): satisfied"
"$HATP" plan "$CD" -s "$CP" -g 'CleanTable(TABLE1)' --no-social-rules > "$TMP/norules"; check "--no-social-rules" 0 $?
contains "without rules the put-down plan is cheaper" "$TMP/norules" "cost: 14"
"$HATP" plan "$CD" -s "$CP" -g 'CleanTable(TABLE1)' --social-rules '{"disable": ["PutDownForHuman"]}' --json > "$TMP/off.json"; check "--social-rules disable" 0 $?
contains "disabled rule: cost 14" "$TMP/off.json" '"cost": 14'
contains "JSON has the report" "$TMP/off.json" '"social_rules"'
"$HATP" plan "$CD" -s "$CP" -g 'CleanTable(TABLE1)' --social-rules '{"disable": ["NoSuchRule"]}' > "$TMP/badrule" 2>&1; check "unknown rule is a usage error" 2 $?
contains "unknown rule named" "$TMP/badrule" "NoSuchRule"
"$HATP" plan "$CD" -s "$CP" -g 'CleanTable(TABLE1)' --social-rules '{nope' > "$TMP/badjson" 2>&1; check "bad JSON is a usage error" 2 $?
# HDDL: an IPC plan written by plan --format ipc, checked by verify --hddl; a corrupted one fails.
HD="$SRC/planner/tests/hddl/loops-domain.hddl"; HP="$SRC/planner/tests/hddl/loops-tour.hddl"
"$HATP" plan --hddl "$HD" "$HP" --format ipc > "$TMP/tour.ipc" 2>/dev/null; check "plan --hddl --format ipc" 0 $?
"$HATP" verify --hddl "$HD" "$HP" --plan "$TMP/tour.ipc" > "$TMP/tour.verify"; check "verify --hddl accepts the IPC plan" 0 $?
contains "verify --hddl counts actions" "$TMP/tour.verify" "valid: "
sed 's/-> go-step/-> go-there/' "$TMP/tour.ipc" > "$TMP/tour-bad.ipc"
"$HATP" verify --hddl "$HD" "$HP" --plan "$TMP/tour-bad.ipc" > "$TMP/tour-bad.verify"; check "verify --hddl rejects a wrong method" 1 $?
contains "verify --hddl says why" "$TMP/tour-bad.verify" "invalid:"

# --transform: the HDDL transformations named on the command line (the library reads no
# environment variable); an unknown name is a usage error.
"$HATP" check --hddl "$HD" "$HP" --transform none > "$TMP/tnone"; check "check --hddl --transform none" 0 $?
contains "check --hddl names the transformations" "$TMP/tnone" "transformations none: pullup 0 literals"
"$HATP" plan --hddl "$HD" "$HP" --transform pulup > "$TMP/tbad" 2>&1; check "unknown transformation refused" 2 $?
contains "the unknown transformation is named" "$TMP/tbad" "pulup"
"$HATP" plan --no-such-flag > /dev/null 2>&1; check "an unknown flag is a usage error" 2 $?

# export --hddl: DWR as HDDL, planned (same cost as the HATP original, 21) and verified.
"$HATP" export --hddl "$D" -s "$P" -g 'Transport(C1,P21); Transport(C2,P22)' \
  --out-domain "$TMP/dwr-domain.hddl" --out-problem "$TMP/dwr-problem.hddl"; check "export --hddl DWR" 0 $?
"$HATP" check --hddl "$TMP/dwr-domain.hddl" "$TMP/dwr-problem.hddl" > "$TMP/xcheck" 2>&1; check "exported HDDL compiles" 0 $?
contains "exported HDDL has no warnings" "$TMP/xcheck" "0 warnings"
"$HATP" plan --hddl "$TMP/dwr-domain.hddl" "$TMP/dwr-problem.hddl" --mode optimal --format ipc > "$TMP/dwr.ipc"; check "plan the exported HDDL" 0 $?
"$HATP" verify --hddl "$TMP/dwr-domain.hddl" "$TMP/dwr-problem.hddl" --plan "$TMP/dwr.ipc" > "$TMP/dwr.verify"; check "verify the exported plan" 0 $?
contains "exported plan costs as much as the HATP one" "$TMP/dwr.verify" "valid: 11 actions, cost 21"
printf 'factdatabase { define entityAttributes Agent { static atom int n; } }\nHTN {\n  action A(Agent R) { cost { R.n * 2 }; }\n}\n' > "$TMP/arith.hatp"
"$HATP" export --hddl "$TMP/arith.hatp" -s <(echo 'R = new Agent; R.n = 3;') -g 'A(R)' > /dev/null 2> "$TMP/arith.err"; check "export refuses a cost over the state" 1 $?
contains "export names the place" "$TMP/arith.err" "arith.hatp:3:34: error: the cost of 'A'"
# No plan: where the search failed deepest (nobody reaches the shelf, so BOOK1 cannot be stored).
printf 'HUMAN1.canReach = {TABLE1, BIN1};\n' > "$TMP/noshelf.hatp"
"$HATP" plan "$CD" -s "$CP" -s "$TMP/noshelf.hatp" -g 'CleanTable(TABLE1)' --no-social-rules > "$TMP/why"; check "no plan exits 1" 1 $?
contains "no plan status" "$TMP/why" "status: no_plan"
contains "why names the task, the method and the failing condition" "$TMP/why" 'why: deepest failure, after 9 actions: Store(HUMAN1, BOOK1), method Store, decomposition 0: the precondition `EXIST(Bin X, {X == O.storage;}, {X >> A.canReach;})` does not hold ('"$CD"':220:9)'
contains "why names the other decomposition's condition" "$TMP/why" 'decomposition 1: `EXIST(Shelf X, {X == O.storage;}, {X >> A.canReach;})` ('"$CD"':230:9)'
contains "why lists the enclosing tasks" "$TMP/why" "  within HandleObject(BOOK1, TABLE1)"
"$HATP" plan "$CD" -s "$CP" -s "$TMP/noshelf.hatp" -g 'CleanTable(TABLE1)' --no-social-rules --json > "$TMP/why.json"
contains "the JSON explanation names the kind" "$TMP/why.json" '"kind": "method_precondition"'
contains "the JSON explanation has the location" "$TMP/why.json" '"location": "'"$CD"':230:9"'
"$HATP" plan "$CD" -s "$CP" -s "$TMP/noshelf.hatp" -g 'CleanTable(TABLE1)' > "$TMP/why-rules"
contains "with the rules, why names the hard rule" "$TMP/why-rules" "the hard social rule PutDownForHuman rejects the plan so far"
exit $fail
