#include "hatp/dds/dds_common.hpp"

#include <arpa/inet.h>
#include <net/if.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <istream>
#include <map>
#include <mutex>

#include "hatp/server/json_body.hpp"

namespace hatp::dds {

using nlohmann::json;

std::string loopbackConfig(int maxParticipants) {
  // Without this Cyclone picks the machine's first network interface and multicasts
  // discovery on it: tests would leave the machine and hear other hosts.
  return "<CycloneDDS><Domain Id=\"any\">"
         "<General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
         "<AllowMulticast>false</AllowMulticast></General>"
         "<Discovery><Peers><Peer address=\"127.0.0.1\"/></Peers>"
         "<ParticipantIndex>auto</ParticipantIndex>"
         "<MaxAutoParticipantIndex>" +
         std::to_string(maxParticipants) +
         "</MaxAutoParticipantIndex></Discovery>"
         "</Domain></CycloneDDS>";
}

int64_t nowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

dds_return_t check(dds_return_t rc, const char* what) {
  if (rc < 0) throw DdsError(std::string(what) + ": " + dds_strretcode(rc));
  return rc;
}

namespace {

bool operatorConfig() {
  const char* uri = std::getenv("CYCLONEDDS_URI");
  return uri && *uri;
}

// Cyclone 0.10 binds a participant's receiving unicast sockets (discovery and user data) to
// the wildcard address whatever interface its configuration names (ddsi_udp_create_conn binds
// "to any" for receiving sockets; only the transmit socket gets the interface's address), so
// the loopback configuration alone still takes packets from every interface (issue 16,
// defect 8). There is no configuration element for it in 0.10, so the process binds those
// sockets to the loopback device itself: the kernel then hands them only packets that came
// in on lo. Sockets are recognised as this domain's by their port (Cyclone's default mapping:
// 7400 + 250 x domain + 0..249).
void pinDomainSocketsToLoopback(uint32_t domain) {
  const int low = 7400 + 250 * static_cast<int>(domain), high = low + 250;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/fd", ec)) {
    int fd = -1;
    try {
      fd = std::stoi(entry.path().filename().string());
    } catch (const std::exception&) {
      continue;
    }
    int type = 0;
    socklen_t len = sizeof(type);
    if (getsockopt(fd, SOL_SOCKET, SO_TYPE, &type, &len) != 0 || type != SOCK_DGRAM) continue;
    sockaddr_storage addr{};
    len = sizeof(addr);
    if (getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) continue;
    int port = 0;
    bool wildcard = false;
    if (addr.ss_family == AF_INET) {
      const auto& a4 = reinterpret_cast<const sockaddr_in&>(addr);
      port = ntohs(a4.sin_port);
      wildcard = a4.sin_addr.s_addr == htonl(INADDR_ANY);
    } else if (addr.ss_family == AF_INET6) {
      const auto& a6 = reinterpret_cast<const sockaddr_in6&>(addr);
      port = ntohs(a6.sin6_port);
      wildcard = std::memcmp(&a6.sin6_addr, &in6addr_any, sizeof(in6addr_any)) == 0;
    }
    if (!wildcard || port < low || port >= high) continue;
    char device[IFNAMSIZ + 1] = {0};
    len = sizeof(device) - 1;
    if (getsockopt(fd, SOL_SOCKET, SO_BINDTODEVICE, device, &len) == 0 && device[0]) continue;
    static const char kLoopback[] = "lo";
    if (setsockopt(fd, SOL_SOCKET, SO_BINDTODEVICE, kLoopback, sizeof(kLoopback)) != 0)
      throw DdsError("cannot restrict the DDS socket on port " + std::to_string(port) +
                     " to the loopback interface (SO_BINDTODEVICE): " + std::strerror(errno) +
                     "; set CYCLONEDDS_URI to choose the network configuration explicitly");
  }
}

// A domain is created once per process; its handle must outlive every participant on it.
void ensureDomain(uint32_t domain) {
  static std::mutex mutex;
  static std::map<uint32_t, dds_entity_t> created;
  if (operatorConfig()) return;  // the operator's configuration wins
  std::lock_guard lock(mutex);
  if (created.count(domain)) return;
  std::string xml = loopbackConfig();
  dds_entity_t d = dds_create_domain(domain, xml.c_str());
  if (d < 0 && d != DDS_RETCODE_PRECONDITION_NOT_MET)
    throw DdsError("creating DDS domain " + std::to_string(domain) + ": " + dds_strretcode(d));
  created[domain] = d;
}

struct QosDeleter {
  void operator()(dds_qos_t* q) const { dds_delete_qos(q); }
};
using Qos = std::unique_ptr<dds_qos_t, QosDeleter>;

// QoS per topic (docs/dds.md): everything reliable and transient-local. Updates and statuses
// are events that must all arrive: writers and readers keep all (a slow reader slows the
// writer down instead of losing samples), and the writer keeps the last samples of each
// instance for readers that join later (a restarted hatpd). Plans and dispatches are state:
// the last sample per instance is all that matters.
Qos topicQos(Topic t, bool writer) {
  Qos q(dds_create_qos());
  // hatpd's acknowledgements must never hold its bridge thread up: a writer of a sample that
  // is not answered in time gives up (and can publish it again, which is then a duplicate).
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE,
                       t == Topic::UpdateAck ? DDS_MSECS(100) : DDS_SECS(10));
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  switch (t) {
    case Topic::UpdateAck:
      // One answer per sample (the key includes its source_seq and timestamp); kept for a
      // writer whose reader matched hatpd's writer only after the answer was written (hatpd
      // unregisters old answers, DdsBridge::kAcksKept). The writer's reader keeps them all.
      if (writer) {
        dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
        dds_qset_durability_service(q.get(), 0, DDS_HISTORY_KEEP_LAST, 1, DDS_LENGTH_UNLIMITED,
                                    DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
      } else {
        dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
      }
      break;
    case Topic::WorldUpdate:
    case Topic::ActionStatus:
      dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
      if (writer)
        dds_qset_durability_service(q.get(), 0, DDS_HISTORY_KEEP_LAST,
                                    t == Topic::WorldUpdate ? 1000 : 1, DDS_LENGTH_UNLIMITED,
                                    DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
      break;
    case Topic::PlanVersion:
    case Topic::PlanDispatch:
      dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
      break;
  }
  return q;
}

const dds_topic_descriptor_t* descriptor(Topic t) {
  switch (t) {
    case Topic::WorldUpdate:
      return &hatp_dds_WorldUpdate_desc;
    case Topic::ActionStatus:
      return &hatp_dds_ActionStatus_desc;
    case Topic::PlanVersion:
      return &hatp_dds_PlanVersion_desc;
    case Topic::PlanDispatch:
      return &hatp_dds_PlanDispatch_desc;
    case Topic::UpdateAck:
      return &hatp_dds_UpdateAck_desc;
  }
  return nullptr;
}

const char* topicName(Topic t) {
  switch (t) {
    case Topic::WorldUpdate:
      return "hatp_WorldUpdate";
    case Topic::ActionStatus:
      return "hatp_ActionStatus";
    case Topic::PlanVersion:
      return "hatp_PlanVersion";
    case Topic::PlanDispatch:
      return "hatp_PlanDispatch";
    case Topic::UpdateAck:
      return "hatp_UpdateAck";
  }
  return "";
}

}  // namespace

std::vector<std::pair<std::string, std::string>> securityProperties(const std::string& dir) {
  namespace fs = std::filesystem;
  const char* env = std::getenv("HATP_DDS_SECURITY_PLUGINS");
  fs::path plugins = env && *env ? env : HATP_DDS_SECURITY_PLUGIN_DIR;
  std::vector<std::pair<std::string, std::string>> props;
  auto plugin = [&](const char* kind, const char* file, const char* name) {
    fs::path lib = plugins / file;
    if (!fs::exists(lib))
      throw DdsError("DDS Security plugin " + lib.string() +
                     " not found (Debian: libddsc0debian; or set HATP_DDS_SECURITY_PLUGINS)");
    std::string prefix = std::string("dds.sec.") + kind + ".library.";
    props.emplace_back(prefix + "path", lib.string());
    props.emplace_back(prefix + "init", std::string("init_") + name);
    props.emplace_back(prefix + "finalize", std::string("finalize_") + name);
  };
  plugin("auth", "libdds_security_auth.so", "authentication");
  plugin("crypto", "libdds_security_crypto.so", "crypto");
  plugin("access", "libdds_security_ac.so", "access_control");
  auto file = [&](const char* key, const char* name) {
    fs::path f = fs::absolute(fs::path(dir) / name);
    if (!fs::exists(f)) throw DdsError("DDS Security: " + f.string() + " is missing");
    props.emplace_back(key, "file:" + f.string());
  };
  file("dds.sec.auth.identity_ca", "identity_ca.pem");
  file("dds.sec.auth.identity_certificate", "identity.pem");
  file("dds.sec.auth.private_key", "identity_key.pem");
  file("dds.sec.access.permissions_ca", "permissions_ca.pem");
  file("dds.sec.access.governance", "governance.p7s");
  file("dds.sec.access.permissions", "permissions.p7s");
  return props;
}

Participant::Participant(const DdsOptions& options) {
  ensureDomain(options.domain);
  Qos pq(dds_create_qos());
  if (!options.securityDir.empty())
    for (const auto& [key, value] : securityProperties(options.securityDir))
      dds_qset_prop(pq.get(), key.c_str(), value.c_str());
  participant_ = dds_create_participant(options.domain, pq.get(), nullptr);
  if (participant_ < 0)
    throw DdsError("creating a DDS participant on domain " + std::to_string(options.domain) + ": " +
                   dds_strretcode(participant_));
  if (!operatorConfig()) {
    try {
      pinDomainSocketsToLoopback(options.domain);
    } catch (...) {
      dds_delete(participant_);
      throw;
    }
  }
  Qos q(dds_create_qos());
  if (!options.partition.empty()) dds_qset_partition1(q.get(), options.partition.c_str());
  try {
    publisher_ =
        check(dds_create_publisher(participant_, q.get(), nullptr), "dds_create_publisher");
    subscriber_ =
        check(dds_create_subscriber(participant_, q.get(), nullptr), "dds_create_subscriber");
  } catch (...) {
    dds_delete(participant_);
    throw;
  }
}

Participant::~Participant() {
  if (participant_ > 0) dds_delete(participant_);
}

dds_entity_t Participant::topic(Topic t) {
  dds_entity_t& slot = topics_[static_cast<int>(t)];
  if (!slot)
    slot = check(dds_create_topic(participant_, descriptor(t), topicName(t), nullptr, nullptr),
                 "dds_create_topic");
  return slot;
}

dds_entity_t Participant::writer(Topic t) {
  Qos q = topicQos(t, true);
  return check(dds_create_writer(publisher_, topic(t), q.get(), nullptr), "dds_create_writer");
}

dds_entity_t Participant::reader(Topic t) {
  Qos q = topicQos(t, false);
  return check(dds_create_reader(subscriber_, topic(t), q.get(), nullptr), "dds_create_reader");
}

// ------------------------------------------------------------------ arena

char* SampleArena::str(const std::string& s) {
  strings_.push_back(s);
  return strings_.back().data();
}

dds_sequence_string SampleArena::strings(const std::vector<std::string>& items) {
  pointers_.emplace_back();
  for (const auto& s : items) pointers_.back().push_back(str(s));
  dds_sequence_string seq{};
  seq._length = seq._maximum = static_cast<uint32_t>(items.size());
  seq._buffer = pointers_.back().data();
  seq._release = false;
  return seq;
}

// ------------------------------------------------------------------ conversions

std::string printable(const char* s) {
  std::string in = s ? s : "", out;
  for (size_t i = 0; i < in.size();) {
    // The longest valid sequence starting here (1 to 4 bytes), else one replaced byte.
    size_t len = 0;
    for (size_t n = 1; n <= 4 && i + n <= in.size() && len == 0; ++n)
      if (hatp::server::validUtf8(std::string_view(in).substr(i, n))) len = n;
    if (len) {
      out.append(in, i, len);
      i += len;
    } else {
      out += "\xEF\xBF\xBD";  // U+FFFD
      ++i;
    }
  }
  return out;
}

std::string describeSample(const hatp_dds_WorldUpdate& s) {
  return "WorldUpdate(session " + printable(s.session) + ", source " + printable(s.source) +
         ", source_seq " + std::to_string(s.source_seq) + ")";
}

std::string describeSample(const hatp_dds_ActionStatus& s) {
  return "ActionStatus(plan " + printable(s.plan) + ", action " + std::to_string(s.action) + ", " +
         actionStateName(s.state) + ")";
}

namespace {

// A sample's string as its bytes (keys: the answer must name the sample exactly).
std::string text(const char* s) {
  return s ? s : "";
}

// Strings for the JSON forms that are printed (watch): printable() of each.
std::vector<std::string> texts(const dds_sequence_string& seq) {
  std::vector<std::string> out;
  for (uint32_t i = 0; i < seq._length; ++i) out.push_back(printable(seq._buffer[i]));
  return out;
}

// A string of a sample that goes into the request body hatpd applies: DDS strings are any
// bytes, JSON strings (the journal, the answers, the event stream) must be UTF-8.
bool utf8Field(const char* s, const std::string& path, std::string& out, std::string& error) {
  out = text(s);
  if (hatp::server::validUtf8(out)) return true;
  error = path + ": not UTF-8: '" + printable(s) + "'";
  return false;
}

// A DDS string ends at its first NUL: "a\u0000b" would reach hatpd as "a" (another session,
// and an answer the tool does not recognize).
std::string noNul(std::string s, const std::string& path) {
  if (s.find('\0') != std::string::npos)
    throw std::invalid_argument(path + ": must not contain NUL (\\u0000): DDS strings end there");
  return s;
}

// `j[key]` as a string; throws with the JSON path.
std::string stringAt(const json& j, const char* key, const std::string& path, bool required) {
  if (!j.contains(key)) {
    if (required) throw std::invalid_argument(path + "/" + key + ": missing");
    return "";
  }
  if (!j[key].is_string()) throw std::invalid_argument(path + "/" + key + ": must be a string");
  return noNul(j[key].get<std::string>(), path + "/" + key);
}

int64_t intAt(const json& j, const char* key, const std::string& path, int64_t dflt) {
  if (!j.contains(key)) return dflt;
  if (!j[key].is_number_integer())
    throw std::invalid_argument(path + "/" + key + ": must be an integer");
  // An unsigned value past INT64_MAX would wrap to a negative number.
  if (j[key].is_number_unsigned() && j[key].get<uint64_t>() > uint64_t(INT64_MAX))
    throw std::invalid_argument(path + "/" + key + ": out of range (at most " +
                                std::to_string(INT64_MAX) + ")");
  return j[key].get<int64_t>();
}

// The value of a change in the JSON form: which of value/add/remove, and its JSON text.
hatp_dds_ChangeOp changeOp(const json& c, const std::string& path, std::string& value) {
  int forms = c.contains("value") + c.contains("add") + c.contains("remove");
  if (forms != 1) throw std::invalid_argument(path + ": give exactly one of value, add, remove");
  if (c.contains("value")) return value = c["value"].dump(), hatp_dds_CHANGE_SET;
  if (c.contains("add")) return value = c["add"].dump(), hatp_dds_CHANGE_ADD;
  return value = c["remove"].dump(), hatp_dds_CHANGE_REMOVE;
}

const char* opKey(hatp_dds_ChangeOp op) {
  switch (op) {
    case hatp_dds_CHANGE_ADD:
      return "add";
    case hatp_dds_CHANGE_REMOVE:
      return "remove";
    default:
      return "value";
  }
}

// The wire form of the HTTP field `occupancy`'s points: base64 of little-endian float32.
constexpr char kBase64Digits[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

std::string floatsToBase64(const float* xyz, size_t n) {
  std::string bytes(n * 4, '\0');
  for (size_t i = 0; i < n; ++i) {
    uint32_t u;
    std::memcpy(&u, &xyz[i], 4);
    for (int b = 0; b < 4; ++b) bytes[4 * i + b] = char((u >> (8 * b)) & 0xFF);
  }
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (size_t i = 0; i < bytes.size(); i += 3) {
    const size_t left = bytes.size() - i;
    uint32_t group = uint32_t(uint8_t(bytes[i])) << 16;
    if (left > 1) group |= uint32_t(uint8_t(bytes[i + 1])) << 8;
    if (left > 2) group |= uint32_t(uint8_t(bytes[i + 2]));
    out += kBase64Digits[(group >> 18) & 63];
    out += kBase64Digits[(group >> 12) & 63];
    out += left > 1 ? kBase64Digits[(group >> 6) & 63] : '=';
    out += left > 2 ? kBase64Digits[group & 63] : '=';
  }
  return out;
}

std::vector<float> base64ToFloats(const std::string& text, const std::string& path) {
  std::vector<uint8_t> bytes;
  uint32_t acc = 0;
  int bits = 0;
  for (char ch : text) {
    if (ch == '=') break;
    const char* at = std::strchr(kBase64Digits, ch);
    if (!ch || !at) throw std::invalid_argument(path + ": not base64");
    acc = (acc << 6) | uint32_t(at - kBase64Digits);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      bytes.push_back(uint8_t((acc >> bits) & 0xFF));
    }
  }
  if (bytes.size() % 12 != 0)
    throw std::invalid_argument(path + ": " + std::to_string(bytes.size()) +
                                " bytes, expected 12 (float32 x, y, z) per point");
  std::vector<float> out(bytes.size() / 4);
  for (size_t i = 0; i < out.size(); ++i) {
    uint32_t u = 0;
    for (int b = 0; b < 4; ++b) u |= uint32_t(bytes[4 * i + b]) << (8 * b);
    std::memcpy(&out[i], &u, 4);
  }
  return out;
}

void vec3At(const json& item, const char* key, const std::string& path, double* out) {
  if (!item.contains(key)) {
    out[0] = out[1] = out[2] = 0;
    return;
  }
  const json& v = item[key];
  if (!v.is_array() || v.size() != 3)
    throw std::invalid_argument(path + "/" + key + ": must be [x, y, z]");
  for (int a = 0; a < 3; ++a) {
    if (!v[a].is_number())
      throw std::invalid_argument(path + "/" + key + "/" + std::to_string(a) +
                                  ": must be a number");
    out[a] = v[a].get<double>();
  }
}

const char* occupancyKindName(hatp_dds_OccupancyKind k) {
  switch (k) {
    case hatp_dds_OCCUPANCY_CLOUD:
      return "cloud";
    case hatp_dds_OCCUPANCY_OCCUPIED:
      return "occupied";
    case hatp_dds_OCCUPANCY_FREE:
      return "free";
    case hatp_dds_OCCUPANCY_CLEAR:
      return "clear";
  }
  return "";
}

// The JSON form's `occupancy` items (as the HTTP field; points as base64 or as an array of
// numbers) into the sample.
void occupancyToSample(SampleArena& arena, const json& items, hatp_dds_WorldUpdate& s) {
  if (!items.is_array()) throw std::invalid_argument("/occupancy: must be an array");
  auto* out = arena.buffer<hatp_dds_OccupancyItem>(items.size());
  for (size_t i = 0; i < items.size(); ++i) {
    const json& item = items[i];
    const std::string path = "/occupancy/" + std::to_string(i);
    if (!item.is_object()) throw std::invalid_argument(path + ": must be an object");
    hatp_dds_OccupancyItem& o = out[i];
    o = hatp_dds_OccupancyItem{};
    const std::string type = stringAt(item, "type", path, true);
    bool known = false;
    for (auto k : {hatp_dds_OCCUPANCY_CLOUD, hatp_dds_OCCUPANCY_OCCUPIED, hatp_dds_OCCUPANCY_FREE,
                   hatp_dds_OCCUPANCY_CLEAR})
      if (type == occupancyKindName(k)) o.kind = k, known = true;
    if (!known) throw std::invalid_argument(path + "/type: cloud, occupied, free or clear");
    vec3At(item, "origin", path, o.origin);
    vec3At(item, "min", path, o.min);
    vec3At(item, "max", path, o.max);
    if (item.contains("max_range")) {
      if (!item["max_range"].is_number())
        throw std::invalid_argument(path + "/max_range: must be a number");
      o.max_range = item["max_range"].get<double>();
    }
    std::vector<float> xyz;
    if (item.contains("points")) {
      const json& p = item["points"];
      if (p.is_string()) {
        xyz = base64ToFloats(p.get<std::string>(), path + "/points");
      } else if (p.is_array()) {
        for (size_t k = 0; k < p.size(); ++k) {
          if (!p[k].is_number())
            throw std::invalid_argument(path + "/points/" + std::to_string(k) +
                                        ": must be a number");
          xyz.push_back(p[k].get<float>());
        }
      } else {
        throw std::invalid_argument(path + "/points: base64 float32 x, y, z, or numbers");
      }
    }
    float* buf = arena.buffer<float>(xyz.size());
    std::copy(xyz.begin(), xyz.end(), buf);
    o.points._buffer = buf;
    o.points._length = o.points._maximum = static_cast<uint32_t>(xyz.size());
  }
  s.occupancy._buffer = out;
  s.occupancy._length = s.occupancy._maximum = static_cast<uint32_t>(items.size());
}

// The sample's occupancy items in the update_request form. The values are checked by the
// service (its JSON paths are the same).
json occupancyToRequest(const hatp_dds_WorldUpdate& s) {
  json items = json::array();
  auto vec = [](const double* v) { return json::array({v[0], v[1], v[2]}); };
  for (uint32_t i = 0; i < s.occupancy._length; ++i) {
    const hatp_dds_OccupancyItem& o = s.occupancy._buffer[i];
    json item = {{"type", occupancyKindName(o.kind)}};
    if (o.kind == hatp_dds_OCCUPANCY_CLOUD) {
      item["origin"] = vec(o.origin);
      item["points"] = floatsToBase64(o.points._buffer, o.points._length);
      if (o.max_range > 0) item["max_range"] = o.max_range;
    } else {
      item["min"] = vec(o.min);
      item["max"] = vec(o.max);
    }
    items.push_back(std::move(item));
  }
  return items;
}

}  // namespace

hatp_dds_WorldUpdate worldUpdateSample(const json& u, SampleArena& arena) {
  if (!u.is_object()) throw std::invalid_argument("/: must be an object");
  hatp_dds_WorldUpdate s{};
  s.session = arena.str(stringAt(u, "session", "", true));
  s.source = arena.str(stringAt(u, "source", "", false));
  s.source_seq = intAt(u, "source_seq", "", 0);
  s.seq = intAt(u, "seq", "", 0);
  s.timestamp_ns = intAt(u, "timestamp_ns", "", nowNs());
  const json empty = json::array();
  const json& changes = u.contains("changes") ? u["changes"] : empty;
  const json& observations = u.contains("observations") ? u["observations"] : empty;
  if (!changes.is_array()) throw std::invalid_argument("/changes: must be an array");
  if (!observations.is_array()) throw std::invalid_argument("/observations: must be an array");
  auto* cs = arena.buffer<hatp_dds_Change>(changes.size());
  for (size_t i = 0; i < changes.size(); ++i) {
    const json& c = changes[i];
    std::string path = "/changes/" + std::to_string(i), value;
    if (!c.is_object()) throw std::invalid_argument(path + ": must be an object");
    hatp_dds_Change& out = cs[i];
    out = hatp_dds_Change{};
    out.entity = arena.str(stringAt(c, "entity", path, true));
    out.attribute = arena.str(stringAt(c, "attribute", path, true));
    out.op = changeOp(c, path, value);
    out.value = arena.str(value);
    std::vector<std::string> observers;
    if (c.contains("observed_by")) {
      if (!c["observed_by"].is_array())
        throw std::invalid_argument(path + "/observed_by: must be an array of agent names");
      for (size_t k = 0; k < c["observed_by"].size(); ++k) {
        if (!c["observed_by"][k].is_string())
          throw std::invalid_argument(path + "/observed_by/" + std::to_string(k) +
                                      ": must be a string");
        observers.push_back(noNul(c["observed_by"][k].get<std::string>(),
                                  path + "/observed_by/" + std::to_string(k)));
      }
      out.restrict_observers = true;
    }
    out.observed_by = arena.strings(observers);
  }
  s.changes._buffer = cs;
  s.changes._length = s.changes._maximum = static_cast<uint32_t>(changes.size());
  auto* os = arena.buffer<hatp_dds_Observation>(observations.size());
  for (size_t i = 0; i < observations.size(); ++i) {
    const json& o = observations[i];
    std::string path = "/observations/" + std::to_string(i), value;
    if (!o.is_object()) throw std::invalid_argument(path + ": must be an object");
    hatp_dds_Observation& out = os[i];
    out = hatp_dds_Observation{};
    out.agent = arena.str(stringAt(o, "agent", path, true));
    out.entity = arena.str(stringAt(o, "entity", path, true));
    out.attribute = arena.str(stringAt(o, "attribute", path, true));
    out.op = changeOp(o, path, value);
    out.value = arena.str(value);
  }
  s.observations._buffer = os;
  s.observations._length = s.observations._maximum = static_cast<uint32_t>(observations.size());
  if (u.contains("occupancy")) occupancyToSample(arena, u["occupancy"], s);
  return s;
}

void writeWorldUpdate(dds_entity_t writer, const json& u) {
  SampleArena arena;
  hatp_dds_WorldUpdate s = worldUpdateSample(u, arena);
  check(dds_write(writer, &s), "dds_write WorldUpdate");
}

bool worldUpdateToRequest(const hatp_dds_WorldUpdate& s, json& body, std::string& error) {
  body = json::object();
  std::string str;
  // The session id is not in the body, but in the Service's answers ("no session ...").
  if (!utf8Field(s.session, "/session", str, error)) return false;
  if (!utf8Field(s.source, "/source", str, error)) return false;
  if (!str.empty()) body["source"] = str;
  if (s.source_seq < 0) return error = "/source_seq: must not be negative", false;
  if (s.source_seq > 0) body["source_seq"] = s.source_seq;
  if (s.seq < 0) return error = "/seq: must not be negative", false;
  if (s.seq > 0) body["seq"] = s.seq;
  auto parseValue = [&](const char* v, const std::string& path, json& out) {
    auto parsed = hatp::server::parseJsonBody(text(v));
    out = parsed ? std::move(*parsed) : json();
    if (!parsed || out.is_object()) {
      error = path + ": not a JSON value (string, number, boolean, null or array): '" +
              printable(v) + "'";
      return false;
    }
    return true;
  };
  // String fields of one change or observation, by key, into `out`.
  auto strings = [&](std::initializer_list<std::pair<const char*, const char*>> fields,
                     const std::string& path, json& out) {
    for (const auto& [key, value] : fields) {
      if (!utf8Field(value, path + "/" + key, str, error)) return false;
      out[key] = str;
    }
    return true;
  };
  if (s.changes._length) {
    json changes = json::array();
    for (uint32_t i = 0; i < s.changes._length; ++i) {
      const hatp_dds_Change& c = s.changes._buffer[i];
      std::string path = "/changes/" + std::to_string(i);
      json v, change = json::object();
      if (!parseValue(c.value, path + "/value", v)) return false;
      if (!strings({{"entity", c.entity}, {"attribute", c.attribute}}, path, change)) return false;
      change[opKey(c.op)] = v;
      if (c.restrict_observers) {
        json observers = json::array();
        for (uint32_t k = 0; k < c.observed_by._length; ++k) {
          std::string at = path + "/observed_by/" + std::to_string(k);
          if (!utf8Field(c.observed_by._buffer[k], at, str, error)) return false;
          observers.push_back(str);
        }
        change["observed_by"] = observers;
      }
      changes.push_back(change);
    }
    body["changes"] = changes;
  }
  if (s.observations._length) {
    json observations = json::array();
    for (uint32_t i = 0; i < s.observations._length; ++i) {
      const hatp_dds_Observation& o = s.observations._buffer[i];
      std::string path = "/observations/" + std::to_string(i);
      json v, obs = json::object();
      if (!parseValue(o.value, path + "/value", v)) return false;
      if (!strings({{"agent", o.agent}, {"entity", o.entity}, {"attribute", o.attribute}}, path,
                   obs))
        return false;
      obs[opKey(o.op)] = v;
      observations.push_back(obs);
    }
    body["observations"] = observations;
  }
  // An unknown kind becomes "type": "", which the update_request schema refuses.
  if (s.occupancy._length) body["occupancy"] = occupancyToRequest(s);
  return true;
}

json worldUpdateToJson(const hatp_dds_WorldUpdate& s) {
  json body;
  std::string error;
  json out = {{"session", printable(s.session)},
              {"source", printable(s.source)},
              {"source_seq", s.source_seq},
              {"seq", s.seq},
              {"timestamp_ns", s.timestamp_ns}};
  if (worldUpdateToRequest(s, body, error)) {
    out["changes"] = body.value("changes", json::array());
    out["observations"] = body.value("observations", json::array());
    // Watchers see the items' kinds and sizes, not megabytes of base64.
    if (body.contains("occupancy")) {
      json summary = json::array();
      for (uint32_t i = 0; i < s.occupancy._length; ++i) {
        const hatp_dds_OccupancyItem& o = s.occupancy._buffer[i];
        summary.push_back({{"type", occupancyKindName(o.kind)}, {"points", o.points._length / 3}});
      }
      out["occupancy"] = summary;
    }
  } else {
    out["error"] = error;
  }
  return out;
}

const char* actionStateName(hatp_dds_ActionState s) {
  switch (s) {
    case hatp_dds_ACTION_STARTED:
      return "started";
    case hatp_dds_ACTION_SUCCEEDED:
      return "succeeded";
    case hatp_dds_ACTION_FAILED:
      return "failed";
  }
  return "unknown";
}

hatp_dds_ActionStatus actionStatusSample(const json& st, SampleArena& arena) {
  if (!st.is_object()) throw std::invalid_argument("/: must be an object");
  hatp_dds_ActionStatus s{};
  s.plan = arena.str(stringAt(st, "plan", "", true));
  int64_t action = intAt(st, "action", "", -1);
  if (action < 0 || action > INT32_MAX)
    throw std::invalid_argument("/action: must be an action index (integer >= 0)");
  s.action = static_cast<int32_t>(action);
  s.session = arena.str(stringAt(st, "session", "", false));
  s.agent = arena.str(stringAt(st, "agent", "", false));
  std::string state = stringAt(st, "status", "", true);
  if (state == "started")
    s.state = hatp_dds_ACTION_STARTED;
  else if (state == "succeeded")
    s.state = hatp_dds_ACTION_SUCCEEDED;
  else if (state == "failed")
    s.state = hatp_dds_ACTION_FAILED;
  else
    throw std::invalid_argument("/status: must be started, succeeded or failed");
  s.reason = arena.str(stringAt(st, "reason", "", false));
  if (st.contains("skip_effects") && !st["skip_effects"].is_boolean())
    throw std::invalid_argument("/skip_effects: must be true or false");
  s.skip_effects = st.value("skip_effects", false);
  s.timestamp_ns = intAt(st, "timestamp_ns", "", nowNs());
  return s;
}

void writeActionStatus(dds_entity_t writer, const json& st) {
  SampleArena arena;
  hatp_dds_ActionStatus s = actionStatusSample(st, arena);
  check(dds_write(writer, &s), "dds_write ActionStatus");
}

bool actionStatusToRequest(const hatp_dds_ActionStatus& s, json& body, std::string& error) {
  if (s.action < 0) return error = "negative action index", false;
  std::string session, plan, reason;
  if (!utf8Field(s.session, "/session", session, error) ||
      !utf8Field(s.plan, "/plan", plan, error) || !utf8Field(s.reason, "/reason", reason, error))
    return false;
  json status = {{"plan", plan}, {"action", s.action}, {"status", actionStateName(s.state)}};
  if (!reason.empty()) status["reason"] = reason;
  if (s.skip_effects) status["apply_effects"] = false;
  // One instance per (plan, action): started is its first report, the outcome its second;
  // a restarted hatpd hears them again and applies neither twice.
  body = {{"source", actionSource(plan, s.action)},
          {"source_seq", actionSourceSeq(s.state)},
          {"action_status", status}};
  return true;
}

PublishLines readPublishLines(std::istream& in) {
  PublishLines out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty()) continue;
    const std::string where = "stdin:" + std::to_string(n) + ": ";
    auto parsed = hatp::server::parseJsonBody(line);
    if (!parsed || !parsed->is_object()) throw std::invalid_argument(where + "not a JSON object");
    json& j = *parsed;
    std::string topic =
        j.contains("topic") && j["topic"].is_string() ? j["topic"].get<std::string>() : "";
    j.erase("topic");
    if (topic == "update")
      out.updates.push_back(std::move(j));
    else if (topic == "status")
      out.statuses.push_back(std::move(j));
    else
      throw std::invalid_argument(where + "/topic must be update or status");
  }
  return out;
}

json actionStatusToJson(const hatp_dds_ActionStatus& s) {
  return {{"session", printable(s.session)},
          {"plan", printable(s.plan)},
          {"action", s.action},
          {"agent", printable(s.agent)},
          {"status", actionStateName(s.state)},
          {"reason", printable(s.reason)},
          {"skip_effects", s.skip_effects},
          {"timestamp_ns", s.timestamp_ns}};
}

const char* planStateName(hatp_dds_PlanState s) {
  switch (s) {
    case hatp_dds_PLAN_EXECUTING:
      return "executing";
    case hatp_dds_PLAN_INVALID:
      return "invalid";
    case hatp_dds_PLAN_COMPLETED:
      return "completed";
    case hatp_dds_PLAN_FAILED:
      return "failed";
  }
  return "unknown";
}

json planVersionToJson(const hatp_dds_PlanVersion& s) {
  json actions = json::array(), order = json::array(), done = json::array();
  for (uint32_t i = 0; i < s.actions._length; ++i) {
    const hatp_dds_PlanAction& a = s.actions._buffer[i];
    actions.push_back({{"id", a.id},
                       {"name", printable(a.name)},
                       {"args", texts(a.args)},
                       {"agents", texts(a.agents)},
                       {"cost", a.cost},
                       {"duration", a.duration}});
  }
  for (uint32_t i = 0; i < s.order._length; ++i)
    order.push_back({s.order._buffer[i].before, s.order._buffer[i].after});
  for (uint32_t i = 0; i < s.done._length; ++i) done.push_back(s.done._buffer[i]);
  return {{"topic", "PlanVersion"},
          {"session", printable(s.session)},
          {"plan", printable(s.plan)},
          {"version", s.version},
          {"goal", printable(s.goal)},
          {"state", planStateName(s.state)},
          {"reason", printable(s.reason)},
          {"replaces", printable(s.replaces)},
          {"actions", actions},
          {"order", order},
          {"done", done},
          {"timestamp_ns", s.timestamp_ns}};
}

json planDispatchToJson(const hatp_dds_PlanDispatch& s) {
  json ready = json::array(), running = json::array();
  for (uint32_t i = 0; i < s.ready._length; ++i) {
    const hatp_dds_DispatchedAction& a = s.ready._buffer[i];
    ready.push_back({{"id", a.id},
                     {"name", printable(a.name)},
                     {"args", texts(a.args)},
                     {"agents", texts(a.agents)},
                     {"actor", a.actor}});
  }
  for (uint32_t i = 0; i < s.running._length; ++i) running.push_back(s.running._buffer[i]);
  return {{"topic", "PlanDispatch"},
          {"session", printable(s.session)},
          {"agent", printable(s.agent)},
          {"plan", printable(s.plan)},
          {"version", s.version},
          {"state", planStateName(s.state)},
          {"ready", ready},
          {"running", running},
          {"remaining", s.remaining},
          {"dispatch_seq", s.dispatch_seq},
          {"timestamp_ns", s.timestamp_ns}};
}

// ------------------------------------------------------------------ acknowledgements

std::string describeAckKey(const AckKey& k) {
  const std::string prefix = "action ";
  if (k.source.compare(0, prefix.size(), prefix) == 0) {
    size_t hash = k.source.rfind('#');
    if (hash != std::string::npos)
      return "ActionStatus(plan " + k.source.substr(prefix.size(), hash - prefix.size()) +
             ", action " + k.source.substr(hash + 1) + ", " +
             (k.sourceSeq == 1 ? "started" : "outcome") + ")";
  }
  return "WorldUpdate(session " + k.session + ", source " + k.source + ", source_seq " +
         std::to_string(k.sourceSeq) + ")";
}

std::string actionSource(const std::string& plan, int64_t action) {
  return "action " + plan + "#" + std::to_string(action);
}

int64_t actionSourceSeq(hatp_dds_ActionState s) {
  return s == hatp_dds_ACTION_STARTED ? 1 : 2;
}

AckKey ackKeyOf(const hatp_dds_WorldUpdate& s) {
  return {text(s.session), text(s.source), s.source_seq, s.timestamp_ns};
}

AckKey ackKeyOf(const hatp_dds_ActionStatus& s) {
  return {text(s.session), actionSource(text(s.plan), s.action), actionSourceSeq(s.state),
          s.timestamp_ns};
}

AckKey worldUpdateAckKey(const json& u) {
  return {u.value("session", ""), u.value("source", ""), u.value("source_seq", int64_t(0)),
          u.value("timestamp_ns", int64_t(0))};
}

AckKey actionStatusAckKey(const json& st) {
  std::string status = st.value("status", "");
  return {st.value("session", ""), actionSource(st.value("plan", ""), st.value("action", 0)),
          status == "started" ? 1 : 2, st.value("timestamp_ns", int64_t(0))};
}

const char* outcomeName(hatp_dds_UpdateOutcome o) {
  switch (o) {
    case hatp_dds_UPDATE_APPLIED:
      return "applied";
    case hatp_dds_UPDATE_DUPLICATE:
      return "duplicate";
    case hatp_dds_UPDATE_REJECTED:
      return "rejected";
  }
  return "unknown";
}

namespace {
void fillAckKey(hatp_dds_UpdateAck& s, SampleArena& arena, const AckKey& k) {
  s.session = arena.str(k.session);
  s.source = arena.str(k.source);
  s.source_seq = k.sourceSeq;
  s.sample_timestamp_ns = k.sampleTimestampNs;
}
}  // namespace

void writeUpdateAck(dds_entity_t writer, const Ack& a) {
  SampleArena arena;
  hatp_dds_UpdateAck s{};
  fillAckKey(s, arena, a.key);
  s.outcome = a.outcome;
  s.seq = a.seq;
  s.last_source_seq = a.lastSourceSeq;
  s.reason = arena.str(a.reason);
  s.timestamp_ns = nowNs();
  check(dds_write(writer, &s), "dds_write UpdateAck");
}

void unregisterUpdateAck(dds_entity_t writer, const AckKey& key) {
  SampleArena arena;
  hatp_dds_UpdateAck s{};
  fillAckKey(s, arena, key);
  s.reason = arena.str("");
  dds_unregister_instance(writer, &s);
}

Ack ackFrom(const hatp_dds_UpdateAck& s) {
  Ack a;
  a.key = {text(s.session), text(s.source), s.source_seq, s.sample_timestamp_ns};
  a.outcome = s.outcome;
  a.seq = s.seq;
  a.lastSourceSeq = s.last_source_seq;
  a.reason = text(s.reason);
  return a;
}

json ackToJson(const Ack& a) {
  json j = {{"topic", "UpdateAck"},
            {"session", a.key.session},
            {"source", a.key.source},
            {"source_seq", a.key.sourceSeq},
            {"sample_timestamp_ns", a.key.sampleTimestampNs},
            {"outcome", outcomeName(a.outcome)},
            {"seq", a.seq}};
  if (a.outcome == hatp_dds_UPDATE_DUPLICATE) j["last_source_seq"] = a.lastSourceSeq;
  if (!a.reason.empty()) j["reason"] = a.reason;
  return j;
}

}  // namespace hatp::dds
