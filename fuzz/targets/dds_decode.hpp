#pragma once
// DDS samples as they travel: serialized by the writer's Cyclone DDS (XCDR2, the types are
// appendable), and on hatpd's side checked (normalized) and read back into a C sample by
// Cyclone, then decoded by hatpd's code (dds_common.cpp, dds_bridge.cpp). The Cyclone calls
// are the ones its default serdata makes; no participant is needed.
#include <dds/ddsi/ddsi_cdrstream.h>
#include <dds/ddsi/q_protocol.h>

#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "harness.hpp"
#include "hatp/dds/dds_common.hpp"
#include "hatp/server/validation.hpp"

namespace hatp::fuzz {

// The CDR body (no encapsulation header) of `sample`, little-endian XCDR2.
inline std::string serialize(const void* sample, const dds_topic_descriptor_t& desc) {
  dds_ostream_t os;
  dds_ostream_init(&os, 0, CDR_ENC_VERSION_2);
  dds_stream_write(&os, static_cast<const char*>(sample), desc.m_ops);
  std::string out(reinterpret_cast<const char*>(os.m_buffer), os.m_index);
  dds_ostream_fini(&os);
  return out;
}

// A sample read back as a receiving Cyclone reads it: false when Cyclone would drop the data
// as malformed. `sample` (desc.m_size bytes) must be freed with freeSample.
inline bool deserialize(std::string_view cdr, bool bswap, const dds_topic_descriptor_t& desc,
                        void* sample) {
  std::vector<char> buf(cdr.begin(), cdr.end());
  buf.resize(buf.size() + 8);  // room for an empty body
  uint32_t off = 0, size = static_cast<uint32_t>(cdr.size());
  if (!dds_stream_normalize_data(buf.data(), &off, size, bswap, CDR_ENC_VERSION_2, desc.m_ops))
    return false;
  std::memset(sample, 0, desc.m_size);
  dds_istream_t is;
  dds_istream_init(&is, size, buf.data(), CDR_ENC_VERSION_2);
  dds_stream_read(&is, static_cast<char*>(sample), desc.m_ops);
  dds_istream_fini(&is);
  return true;
}

inline void freeSample(void* sample, const dds_topic_descriptor_t& desc) {
  dds_stream_free_sample(sample, desc.m_ops);
}

// What hatpd does with a received sample up to the Service (DdsBridge::onUpdate, onStatus,
// apply, reject): convert, validate, and write the texts it logs and journals. The DDS thread
// has no handler for an exception: one escaping here would end hatpd. Returns the body
// hatpd would apply, or null when it would reject the sample.
inline nlohmann::json decodeLikeHatpd(const hatp_dds_WorldUpdate& u) {
  nlohmann::json body;
  std::string error;
  (void)dds::ackKeyOf(u);
  std::string what = dds::describeSample(u);
  (void)dds::worldUpdateToJson(u).dump();  // `hatp-dds watch --topics update` prints it
  if (!dds::worldUpdateToRequest(u, body, error)) {
    (void)nlohmann::json({{"sample", what}, {"error", error}}).dump();  // the event it logs
    return nullptr;
  }
  if (auto v = server::validateRequest("update_request", body)) {
    (void)nlohmann::json({{"sample", what}, {"error", v->message}}).dump();
    return nullptr;
  }
  (void)body.dump();  // journaled
  return body;
}

inline nlohmann::json decodeLikeHatpd(const hatp_dds_ActionStatus& s) {
  nlohmann::json body;
  std::string error;
  (void)dds::ackKeyOf(s);
  std::string what = dds::describeSample(s);
  (void)dds::actionStatusToJson(s).dump();
  if (!dds::actionStatusToRequest(s, body, error)) {
    (void)nlohmann::json({{"sample", what}, {"error", error}}).dump();
    return nullptr;
  }
  if (auto v = server::validateRequest("update_request", body)) {
    (void)nlohmann::json({{"sample", what}, {"error", v->message}}).dump();
    return nullptr;
  }
  (void)body.dump();
  return body;
}

}  // namespace hatp::fuzz
