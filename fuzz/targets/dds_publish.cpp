// `hatp-dds publish`'s input (JSON lines on stdin) through the tool's code: the lines read,
// each turned into its sample, the key the tool then waits for; then the sample serialized as
// Cyclone sends it, read back as hatpd's Cyclone reads it, and decoded by hatpd's code. The
// key hatpd answers with must be the one the tool waits for (else the tool reports "no answer"
// for an update hatpd applied), and the numbers must arrive as written.
#include <cstdint>
#include <sstream>

#include "dds_decode.hpp"

using hatp::fuzz::finding;
using nlohmann::json;
namespace dds = hatp::dds;

namespace {

void sameNumber(const json& j, const char* key, int64_t got) {
  if (j.contains(key) && j[key] != json(got))
    finding(std::string("/") + key + " " + j[key].dump() + " arrived as " + std::to_string(got));
}

template <class Sample>
void roundTrip(const Sample& s, const dds_topic_descriptor_t& desc, const dds::AckKey& expected) {
  std::string cdr = hatp::fuzz::serialize(&s, desc);
  std::unique_ptr<char[]> received(new char[desc.m_size]);
  if (!hatp::fuzz::deserialize(cdr, false, desc, received.get()))
    finding("Cyclone refuses the sample the tool wrote");
  const Sample& r = *reinterpret_cast<const Sample*>(received.get());
  hatp::fuzz::decodeLikeHatpd(r);
  if (dds::ackKeyOf(r) != expected)
    finding("hatpd answers " + dds::describeAckKey(dds::ackKeyOf(r)) + ", the tool waits for " +
            dds::describeAckKey(expected));
  hatp::fuzz::freeSample(received.get(), desc);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in{std::string(hatp::fuzz::text(data, size))};
  dds::PublishLines lines;
  try {
    lines = dds::readPublishLines(in);
  } catch (const std::invalid_argument& e) {
    if (std::string_view(e.what()).substr(0, 6) != "stdin:") finding(e.what());
    return 0;
  }
  for (json& u : lines.updates) {
    if (!u.contains("timestamp_ns")) u["timestamp_ns"] = 1;  // the tool stamps every sample
    dds::SampleArena arena;
    hatp_dds_WorldUpdate s;
    try {
      s = dds::worldUpdateSample(u, arena);
    } catch (const std::invalid_argument&) {
      continue;  // the tool exits 2 naming the path
    }
    sameNumber(u, "source_seq", s.source_seq);
    sameNumber(u, "seq", s.seq);
    sameNumber(u, "timestamp_ns", s.timestamp_ns);
    roundTrip(s, hatp_dds_WorldUpdate_desc, dds::worldUpdateAckKey(u));
  }
  for (json& st : lines.statuses) {
    if (!st.contains("timestamp_ns")) st["timestamp_ns"] = 1;
    dds::SampleArena arena;
    hatp_dds_ActionStatus s;
    try {
      s = dds::actionStatusSample(st, arena);
    } catch (const std::invalid_argument&) {
      continue;
    }
    sameNumber(st, "action", s.action);
    sameNumber(st, "timestamp_ns", s.timestamp_ns);
    roundTrip(s, hatp_dds_ActionStatus_desc, dds::actionStatusAckKey(st));
  }
  return 0;
}
