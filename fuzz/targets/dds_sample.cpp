// DDS samples as hatpd receives them from the network: any bytes as the CDR body of a
// WorldUpdate or an ActionStatus (first byte: bit 0 the topic, bit 1 big-endian), checked and
// read by Cyclone as its reader does, then decoded by hatpd's code (dds_decode.hpp). Nothing
// may escape as an exception (hatpd's DDS thread would end the process).
//
// Seeds: HATP_FUZZ_DDS_SEEDS=DIR makes the binary write the samples of the `hatp-dds publish`
// lines of fuzz/seeds/dds_publish (read from stdin) into DIR and exit (bench/fuzz does this).
#include <cstdint>
#include <fstream>
#include <iostream>

#include "dds_decode.hpp"

namespace dds = hatp::dds;

namespace {

const dds_topic_descriptor_t& descriptor(bool status) {
  return status ? hatp_dds_ActionStatus_desc : hatp_dds_WorldUpdate_desc;
}

void writeSeed(const std::string& dir, int n, bool status, const std::string& cdr) {
  std::ofstream out(dir + "/sample" + std::to_string(n), std::ios::binary);
  out.put(status ? 1 : 0);
  out << cdr;
}

void writeSeeds(const std::string& dir) {
  dds::PublishLines lines = dds::readPublishLines(std::cin);
  int n = 0;
  for (const auto& u : lines.updates) {
    dds::SampleArena arena;
    try {
      hatp_dds_WorldUpdate s = dds::worldUpdateSample(u, arena);
      writeSeed(dir, n++, false, hatp::fuzz::serialize(&s, descriptor(false)));
    } catch (const std::invalid_argument&) {
    }
  }
  for (const auto& st : lines.statuses) {
    dds::SampleArena arena;
    try {
      hatp_dds_ActionStatus s = dds::actionStatusSample(st, arena);
      writeSeed(dir, n++, true, hatp::fuzz::serialize(&s, descriptor(true)));
    } catch (const std::invalid_argument&) {
    }
  }
  std::cerr << "dds_sample: wrote " << n << " seeds to " << dir << "\n";
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  if (const char* dir = std::getenv("HATP_FUZZ_DDS_SEEDS")) {
    writeSeeds(dir);
    std::exit(0);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool status = data[0] & 1, bswap = data[0] & 2;
  const dds_topic_descriptor_t& desc = descriptor(status);
  std::unique_ptr<char[]> sample(new char[desc.m_size]);
  std::string_view cdr = hatp::fuzz::text(data + 1, size - 1);
  if (!hatp::fuzz::deserialize(cdr, bswap, desc, sample.get())) return 0;
  if (status)
    hatp::fuzz::decodeLikeHatpd(*reinterpret_cast<const hatp_dds_ActionStatus*>(sample.get()));
  else
    hatp::fuzz::decodeLikeHatpd(*reinterpret_cast<const hatp_dds_WorldUpdate*>(sample.get()));
  hatp::fuzz::freeSample(sample.get(), desc);
  return 0;
}
