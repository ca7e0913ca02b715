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

# A recorded point cloud after the scene: geonav without its obstacle goes north; with a cloud
# (text: 'origin x y z', then 'x y z' lines) of a wall across the north corridor it does not.
DIR=$(mktemp -d)
trap 'rm -f "$OUT"; rm -rf "$DIR"' EXIT
python3 - "$SRC/examples/geonav/scene.json" "$DIR" <<'PY'
import json, sys
scene = json.load(open(sys.argv[1]))
del scene["occupancy"]["boxes"]
json.dump(scene, open(sys.argv[2] + "/open.json", "w"))
with open(sys.argv[2] + "/wall.xyz", "w") as f:
    f.write("# a wall across the north corridor seen from WA\norigin 4.0 2.3 1.2\n")
    for i in range(49):
        for k in range(31):
            f.write("5.6 %.2f %.2f\n" % (1.0 + 0.05 * i, 0.05 * k))
with open(sys.argv[2] + "/bad.xyz", "w") as f:
    f.write("origin 4.0 2.3 1.2\n5.6 1.0 nan\n")
PY
cp "$SRC/examples/geonav/problem.hatp" "$DIR/problem.hatp"
"$HATP" plan "$SRC/examples/geonav/geonav.hatp" --state "$DIR/problem.hatp" --scene "$DIR/open.json" \
  --goal 'Reach(L3)' --mode optimal --json > "$OUT"
python3 - "$OUT" <<'PY'
import json, sys
plan = json.load(open(sys.argv[1]))
names = [a["name"] + "(" + ", ".join(a["args"]) + ")" for a in plan["actions"]]
assert names == ["Navigate(R1, L1, WA)", "Navigate(R1, WA, L3)"], names
PY
"$HATP" plan "$SRC/examples/geonav/geonav.hatp" --state "$DIR/problem.hatp" --scene "$DIR/open.json" \
  --scene "$DIR/wall.xyz" --goal 'Reach(L3)' --mode optimal --json > "$OUT"
python3 - "$OUT" <<'PY'
import json, sys
plan = json.load(open(sys.argv[1]))
for a in plan["actions"]:
    for p in a["attachments"][0].get("base_path", []):
        assert not (5.2 < p[0] < 6.0 and p[1] > 0.9), ("through the wall", p)
PY
if "$HATP" plan "$SRC/examples/geonav/geonav.hatp" --state "$DIR/problem.hatp" \
     --scene "$DIR/open.json" --scene "$DIR/bad.xyz" --goal 'Reach(L3)' 2> "$OUT"; then
  echo "bad cloud accepted"; exit 1
fi
grep -q 'bad.xyz:2:9: ' "$OUT" || { cat "$OUT"; exit 1; }
echo ok
