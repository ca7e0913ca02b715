#!/bin/sh
# hatp plan --scene: the library example with geometry, both strategies; the plan JSON carries
# the geometric attachments and the "geometry" report. Usage: cli_scene_test.sh HATP SOURCE_DIR
set -eu
HATP=$1
SRC=$2
OUT=$(mktemp)
trap 'rm -f "$OUT"' EXIT
for STRATEGY in 1 2; do
  "$HATP" plan "$SRC/examples/library/library.hatp" --state "$SRC/examples/library/problem.hatp" \
    --scene "$SRC/examples/library/scene.json" --goal 'BringBook(book2, H1)' --mode first \
    --geometric-strategy $STRATEGY --alternatives 4 --json > "$OUT"
  python3 - "$OUT" $STRATEGY <<'PY'
import json, sys
plan = json.load(open(sys.argv[1]))
names = [a["name"] + "(" + ", ".join(a["args"]) + ")" for a in plan["actions"]]
assert names == ["Navigate(PR2, entrance, shelf_front)", "Pick(H2, book2, shelf)",
                 "Give(H2, book2, PR2)", "Navigate(PR2, shelf_front, member_side)",
                 "Give(PR2, book2, H1)"], names
for a in plan["actions"]:
    att = a["attachments"][0]
    assert att["ok"] and att["args"] == a["args"][:len(att["args"])], att
give = plan["actions"][2]["attachments"][0]
assert give["predicate"] == "canGive" and "object_pose" in give and give["motions"], give
assert plan["geometry"]["strategy"] == int(sys.argv[2]), plan["geometry"]
assert plan["geometry"]["stats"]["computed"] > 0
assert "streams" in plan, "team view missing: " + plan.get("streams_error", "")
PY
done
# A bad scene is a usage error naming the JSON path.
BAD=$(mktemp)
echo '{"agents": [{"name": "R", "urdf": "pr2_like.urdf", "base": {"x": "0"}}]}' > "$BAD"
if "$HATP" plan "$SRC/examples/library/library.hatp" --state "$SRC/examples/library/problem.hatp" \
     --scene "$BAD" --goal 'BringBook(book1, H1)' 2> "$OUT"; then
  rm -f "$BAD"; echo "bad scene accepted"; exit 1
fi
rm -f "$BAD"
grep -q '/agents/0/base/x: expected a number' "$OUT" || { cat "$OUT"; exit 1; }
echo ok
