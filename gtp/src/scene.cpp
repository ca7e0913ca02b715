#include "hatp/gtp/scene.hpp"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

namespace hatp::gtp {

using nlohmann::json;

SceneError::SceneError(std::string path, const std::string& message)
    : std::runtime_error("scene: " + (path.empty() ? std::string("/") : path) + ": " + message),
      path_(std::move(path)),
      message_(message) {}

namespace {

// JSON pointer escaping of one reference token.
std::string escapeToken(const std::string& key) {
  std::string out;
  for (char c : key) {
    if (c == '~')
      out += "~0";
    else if (c == '/')
      out += "~1";
    else
      out += c;
  }
  return out;
}

std::string child(const std::string& path, const std::string& key) {
  return path + "/" + escapeToken(key);
}
std::string child(const std::string& path, size_t index) {
  return path + "/" + std::to_string(index);
}

const char* typeName(const json& j) {
  switch (j.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::string:
      return "a string";
    case json::value_t::array:
      return "an array";
    case json::value_t::object:
      return "an object";
    case json::value_t::binary:
      return "binary data";
    case json::value_t::discarded:
      return "nothing";
    default:
      return "a number";
  }
}

[[noreturn]] void fail(const std::string& path, const std::string& message) {
  throw SceneError(path, message);
}

void expectObject(const json& j, const std::string& path,
                  std::initializer_list<const char*> allowed) {
  if (!j.is_object()) fail(path, std::string("expected an object, found ") + typeName(j));
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool known = false;
    for (const char* a : allowed) known = known || it.key() == a;
    if (!known) {
      std::string list;
      for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
      fail(child(path, it.key()),
           "unknown property '" + it.key() + "' (expected one of: " + list + ")");
    }
  }
}

const json& required(const json& j, const std::string& path, const char* key) {
  auto it = j.find(key);
  if (it == j.end()) fail(path, std::string("missing required property '") + key + "'");
  return *it;
}

const json* optional(const json& j, const char* key) {
  auto it = j.find(key);
  return it == j.end() ? nullptr : &*it;
}

double number(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, std::string("expected a number, found ") + typeName(j));
  double v = j.get<double>();
  if (!std::isfinite(v)) fail(path, "expected a finite number");
  return v;
}

double positive(const json& j, const std::string& path) {
  double v = number(j, path);
  if (v <= 0) fail(path, "expected a positive number, found " + std::to_string(v));
  return v;
}

std::string string(const json& j, const std::string& path) {
  if (!j.is_string()) fail(path, std::string("expected a string, found ") + typeName(j));
  return j.get<std::string>();
}

std::string name(const json& j, const std::string& path) {
  std::string s = string(j, path);
  if (s.empty()) fail(path, "expected a non-empty name");
  return s;
}

const json& array(const json& j, const std::string& path) {
  if (!j.is_array()) fail(path, std::string("expected an array, found ") + typeName(j));
  return j;
}

template <int N>
Eigen::Matrix<double, N, 1> vec(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != N)
    fail(path, "expected an array of " + std::to_string(N) + " numbers");
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = number(j[size_t(i)], child(path, size_t(i)));
  return v;
}

Pose2 pose2(const json& j, const std::string& path) {
  expectObject(j, path, {"x", "y", "theta"});
  Pose2 p;
  p.x = number(required(j, path, "x"), child(path, "x"));
  p.y = number(required(j, path, "y"), child(path, "y"));
  if (auto* t = optional(j, "theta")) p.theta = number(*t, child(path, "theta"));
  return p;
}

// {"xyz": [x, y, z], "rpy": [r, p, y]} or {"xyz": ..., "quaternion": [x, y, z, w]}.
Eigen::Isometry3d pose3(const json& j, const std::string& path) {
  expectObject(j, path, {"xyz", "rpy", "quaternion"});
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  if (auto* p = optional(j, "xyz")) xyz = vec<3>(*p, child(path, "xyz"));
  auto* rpy = optional(j, "rpy");
  auto* quat = optional(j, "quaternion");
  if (rpy && quat) fail(path, "give either 'rpy' or 'quaternion', not both");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = xyz;
  if (rpy) t.linear() = rotationFromRpy(vec<3>(*rpy, child(path, "rpy")));
  if (quat) {
    Eigen::Vector4d q = vec<4>(*quat, child(path, "quaternion"));
    if (q.norm() < 1e-9) fail(child(path, "quaternion"), "the quaternion has zero length");
    t.linear() = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix();
  }
  return t;
}

Shape shape(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, std::string("expected an object, found ") + typeName(j));
  std::string type = string(required(j, path, "type"), child(path, "type"));
  if (type == "box") {
    expectObject(j, path, {"type", "size"});
    Eigen::Vector3d s = vec<3>(required(j, path, "size"), child(path, "size"));
    for (int i = 0; i < 3; ++i)
      if (s[i] <= 0) fail(child(child(path, "size"), size_t(i)), "expected a positive size");
    return Shape::box(s.x(), s.y(), s.z());
  }
  if (type == "cylinder") {
    expectObject(j, path, {"type", "radius", "length"});
    return Shape::cylinder(positive(required(j, path, "radius"), child(path, "radius")),
                           positive(required(j, path, "length"), child(path, "length")));
  }
  if (type == "sphere") {
    expectObject(j, path, {"type", "radius"});
    return Shape::sphere(positive(required(j, path, "radius"), child(path, "radius")));
  }
  fail(child(path, "type"), "unknown shape type '" + type + "' (expected box, cylinder or sphere)");
}

std::map<std::string, double> jointMap(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, std::string("expected an object, found ") + typeName(j));
  std::map<std::string, double> out;
  for (auto it = j.begin(); it != j.end(); ++it)
    out[it.key()] = number(it.value(), child(path, it.key()));
  return out;
}

std::string readFile(const std::filesystem::path& file, const std::string& jsonPath) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(jsonPath, "cannot read '" + file.string() + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

AgentDesc agent(const json& j, const std::string& path, const SceneLoadOptions& options) {
  expectObject(j, path,
               {"name", "kind", "urdf", "urdf_text", "base", "joints", "navigation_joints",
                "end_effectors", "eye", "disable_collisions", "padding"});
  AgentDesc a;
  a.jsonPath = path;
  a.name = name(required(j, path, "name"), child(path, "name"));
  if (auto* k = optional(j, "kind")) {
    a.kind = string(*k, child(path, "kind"));
    if (a.kind != "robot" && a.kind != "human")
      fail(child(path, "kind"), "expected \"robot\" or \"human\", found \"" + a.kind + "\"");
  }
  auto* file = optional(j, "urdf");
  auto* text = optional(j, "urdf_text");
  if (!file && !text) fail(path, "missing 'urdf' (a file) or 'urdf_text' (the document)");
  if (file && text) fail(path, "give either 'urdf' or 'urdf_text', not both");
  if (file) {
    std::string f = name(*file, child(path, "urdf"));
    auto resolved = resolveSceneFile(f, options, child(path, "urdf"));
    a.urdfText = readFile(resolved, child(path, "urdf"));
    a.urdfSource = resolved.string();
  } else {
    a.urdfText = name(*text, child(path, "urdf_text"));
    a.urdfSource = "<inline>";
  }
  if (auto* b = optional(j, "base")) a.base = pose2(*b, child(path, "base"));
  if (auto* q = optional(j, "joints")) a.joints = jointMap(*q, child(path, "joints"));
  if (auto* q = optional(j, "navigation_joints"))
    a.navigationJoints = jointMap(*q, child(path, "navigation_joints"));
  if (auto* list = optional(j, "end_effectors")) {
    std::string lp = child(path, "end_effectors");
    std::set<std::string> names;
    for (size_t i = 0; i < array(*list, lp).size(); ++i) {
      const json& e = (*list)[i];
      std::string ep = child(lp, i);
      expectObject(e, ep, {"name", "link", "base_link", "tool", "max_opening"});
      EndEffectorDesc d;
      d.name = name(required(e, ep, "name"), child(ep, "name"));
      if (!names.insert(d.name).second)
        fail(child(ep, "name"), "duplicate end effector '" + d.name + "'");
      d.link = name(required(e, ep, "link"), child(ep, "link"));
      if (auto* b = optional(e, "base_link")) d.baseLink = name(*b, child(ep, "base_link"));
      if (auto* t = optional(e, "tool")) d.tool = pose3(*t, child(ep, "tool"));
      if (auto* m = optional(e, "max_opening")) {
        d.maxOpening = positive(*m, child(ep, "max_opening"));
        if (d.maxOpening > 1) fail(child(ep, "max_opening"), "expected at most 1 m");
      }
      a.endEffectors.push_back(std::move(d));
    }
  }
  if (auto* e = optional(j, "eye")) {
    std::string ep = child(path, "eye");
    expectObject(*e, ep, {"link", "offset"});
    EyeDesc eye;
    eye.link = name(required(*e, ep, "link"), child(ep, "link"));
    if (auto* o = optional(*e, "offset")) eye.offset = vec<3>(*o, child(ep, "offset"));
    a.eye = eye;
  }
  if (auto* list = optional(j, "disable_collisions")) {
    std::string lp = child(path, "disable_collisions");
    for (size_t i = 0; i < array(*list, lp).size(); ++i) {
      const json& p = (*list)[i];
      std::string pp = child(lp, i);
      if (!p.is_array() || p.size() != 2) fail(pp, "expected a pair of link names");
      a.disabledCollisions.emplace_back(name(p[0], child(pp, size_t(0))),
                                        name(p[1], child(pp, size_t(1))));
    }
  }
  if (auto* p = optional(j, "padding")) {
    a.padding = number(*p, child(path, "padding"));
    if (a.padding < 0 || a.padding > 0.2)
      fail(child(path, "padding"), "expected a padding between 0 and 0.2 m");
  }
  return a;
}

BodyDesc body(const json& j, const std::string& path) {
  expectObject(j, path, {"name", "shape", "pose"});
  BodyDesc b;
  b.jsonPath = path;
  b.name = name(required(j, path, "name"), child(path, "name"));
  b.shape = shape(required(j, path, "shape"), child(path, "shape"));
  if (auto* p = optional(j, "pose")) b.pose = pose3(*p, child(path, "pose"));
  return b;
}

void region2(const json& j, const std::string& path, Eigen::Vector2d& lo, Eigen::Vector2d& hi) {
  expectObject(j, path, {"min", "max"});
  lo = vec<2>(required(j, path, "min"), child(path, "min"));
  hi = vec<2>(required(j, path, "max"), child(path, "max"));
  for (int i = 0; i < 2; ++i)
    if (!(lo[i] < hi[i])) fail(child(path, "max"), "each 'max' must be greater than 'min'");
}

LocationDesc location(const json& j, const std::string& path) {
  expectObject(j, path, {"name", "pose", "region", "theta"});
  LocationDesc l;
  l.jsonPath = path;
  l.name = name(required(j, path, "name"), child(path, "name"));
  auto* p = optional(j, "pose");
  auto* r = optional(j, "region");
  if (!p && !r) fail(path, "missing 'pose' (a base pose) or 'region' (an area of the floor)");
  if (p && r) fail(path, "give either 'pose' or 'region', not both");
  if (p) {
    l.pose = pose2(*p, child(path, "pose"));
    if (optional(j, "theta")) fail(child(path, "theta"), "'theta' goes with a 'region' only");
  } else {
    region2(*r, child(path, "region"), l.regionMin, l.regionMax);
    if (auto* t = optional(j, "theta")) l.theta = number(*t, child(path, "theta"));
  }
  return l;
}

SupportDesc support(const json& j, const std::string& path) {
  expectObject(j, path, {"name", "furniture", "region", "margin"});
  SupportDesc s;
  s.jsonPath = path;
  s.name = name(required(j, path, "name"), child(path, "name"));
  s.furniture = name(required(j, path, "furniture"), child(path, "furniture"));
  if (auto* r = optional(j, "region")) {
    Eigen::Vector2d lo, hi;
    region2(*r, child(path, "region"), lo, hi);
    s.regionMin = lo;
    s.regionMax = hi;
  }
  if (auto* m = optional(j, "margin")) {
    s.margin = number(*m, child(path, "margin"));
    if (s.margin < 0) fail(child(path, "margin"), "expected a margin >= 0");
  }
  return s;
}

OccupancyDesc occupancy(const json& j, const std::string& path, const SceneLoadOptions& options) {
  expectObject(j, path, {"file", "resolution", "boxes", "points"});
  OccupancyDesc o;
  if (auto* f = optional(j, "file")) {
    std::string p = child(path, "file");
    std::string n = name(*f, p);
    if (!n.ends_with(".bt") && !n.ends_with(".ot"))
      fail(p, "expected an OctoMap file ending in .bt or .ot");
    o.file = resolveSceneFile(n, options, p).string();
    if (optional(j, "resolution"))
      fail(child(path, "resolution"), "the resolution comes from the file");
  }
  if (auto* r = optional(j, "resolution")) {
    o.resolution = positive(*r, child(path, "resolution"));
    if (o.resolution < 0.001 || o.resolution > 2)
      fail(child(path, "resolution"), "expected a resolution between 0.001 and 2 m");
  }
  if (auto* list = optional(j, "boxes")) {
    std::string lp = child(path, "boxes");
    for (size_t i = 0; i < array(*list, lp).size(); ++i) {
      const json& b = (*list)[i];
      std::string bp = child(lp, i);
      expectObject(b, bp, {"min", "max"});
      Eigen::Vector3d lo = vec<3>(required(b, bp, "min"), child(bp, "min"));
      Eigen::Vector3d hi = vec<3>(required(b, bp, "max"), child(bp, "max"));
      for (int k = 0; k < 3; ++k)
        if (!(lo[k] < hi[k])) fail(child(bp, "max"), "each 'max' must be greater than 'min'");
      o.boxes.emplace_back(lo, hi);
    }
  }
  if (auto* list = optional(j, "points")) {
    std::string lp = child(path, "points");
    for (size_t i = 0; i < array(*list, lp).size(); ++i)
      o.points.push_back(vec<3>((*list)[i], child(lp, i)));
  }
  return o;
}

template <typename T, typename F>
std::vector<T> list(const json& scene, const char* key, F&& parse) {
  std::vector<T> out;
  if (auto* l = optional(scene, key)) {
    std::string lp = child("", key);
    for (size_t i = 0; i < array(*l, lp).size(); ++i) out.push_back(parse((*l)[i], child(lp, i)));
  }
  return out;
}

}  // namespace

std::filesystem::path resolveSceneFile(const std::string& name, const SceneLoadOptions& options,
                                       const std::string& jsonPath) {
  namespace fs = std::filesystem;
  fs::path p(name);
  std::vector<fs::path> tried;
  auto ok = [&](const fs::path& c) {
    tried.push_back(c);
    std::error_code ec;
    return fs::is_regular_file(c, ec);
  };
  if (p.is_absolute()) {
    if (ok(p)) return p;
  } else {
    std::vector<fs::path> dirs{options.baseDir};
    dirs.insert(dirs.end(), options.modelPaths.begin(), options.modelPaths.end());
    if (const char* env = std::getenv("HATP_GTP_MODEL_PATH"); env && *env) dirs.emplace_back(env);
#ifdef HATP_GTP_MODEL_DIR
    dirs.emplace_back(HATP_GTP_MODEL_DIR);
#endif
    for (const auto& d : dirs)
      if (ok(d / p)) return (d / p).lexically_normal();
  }
  std::string where;
  for (const auto& t : tried) where += (where.empty() ? "" : ", ") + t.string();
  fail(jsonPath, "file '" + name + "' not found (looked at: " + where + ")");
}

SceneDesc parseScene(const json& j, const SceneLoadOptions& options) {
  expectObject(j, "",
               {"$schema", "name", "bounds", "agents", "furniture", "objects", "locations",
                "supports", "occupancy"});
  SceneDesc s;
  if (auto* n = optional(j, "name")) s.name = string(*n, "/name");
  if (auto* b = optional(j, "bounds")) {
    Eigen::Vector2d lo, hi;
    region2(*b, "/bounds", lo, hi);
    s.bounds = Eigen::AlignedBox2d(lo, hi);
  }
  s.agents = list<AgentDesc>(
      j, "agents", [&](const json& a, const std::string& p) { return agent(a, p, options); });
  s.furniture = list<BodyDesc>(j, "furniture", body);
  s.objects = list<BodyDesc>(j, "objects", body);
  s.locations = list<LocationDesc>(j, "locations", location);
  s.supports = list<SupportDesc>(j, "supports", support);
  if (auto* o = optional(j, "occupancy")) s.occupancy = occupancy(*o, "/occupancy", options);

  // One namespace for every named entity: the planner refers to them all by name.
  std::map<std::string, std::string> seen;
  auto claim = [&](const std::string& n, const std::string& path) {
    auto [it, fresh] = seen.emplace(n, path);
    if (!fresh) fail(path + "/name", "duplicate name '" + n + "' (also at " + it->second + ")");
  };
  for (const auto& a : s.agents) claim(a.name, a.jsonPath);
  for (const auto& b : s.furniture) claim(b.name, b.jsonPath);
  for (const auto& b : s.objects) claim(b.name, b.jsonPath);
  for (const auto& l : s.locations) claim(l.name, l.jsonPath);
  for (const auto& sp : s.supports) claim(sp.name, sp.jsonPath);
  for (const auto& sp : s.supports) {
    const BodyDesc* f = nullptr;
    for (const auto& b : s.furniture)
      if (b.name == sp.furniture) f = &b;
    if (!f) fail(sp.jsonPath + "/furniture", "no furniture named '" + sp.furniture + "'");
    if (f->shape.type != Shape::Type::Box)
      fail(sp.jsonPath + "/furniture", "support surfaces need box furniture, '" + f->name +
                                           "' is a " + toString(f->shape.type));
  }
  return s;
}

SceneDesc parseSceneText(const std::string& text, const SceneLoadOptions& options) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    // parse_error, and out_of_range for a number past the double range (1e999).
    fail("", std::string("invalid JSON: ") + e.what());
  }
  return parseScene(j, options);
}

SceneDesc loadSceneFile(const std::filesystem::path& file, SceneLoadOptions options) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw SceneError("", "cannot read scene file '" + file.string() + "'");
  std::ostringstream text;
  text << in.rdbuf();
  if (options.baseDir == ".")
    options.baseDir = file.parent_path().empty() ? "." : file.parent_path();
  return parseSceneText(text.str(), options);
}

}  // namespace hatp::gtp
