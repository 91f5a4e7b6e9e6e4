// The tests' own MCAP reader, written from the specification apart from the writer: it
// walks every record of a file (opcode u8, content length u64 LE) and checks the structure
// an indexed MCAP must have, throwing std::runtime_error with the byte offset and the
// problem at the first violation:
//   - the magic at both ends, the Header first, the Footer last;
//   - the data section: Chunks (uncompressed; size and zlib CRC-32 of their records), each
//     followed by exactly one Message Index per channel with messages in it, whose entries
//     are exactly that chunk's messages of the channel (log time, offset of the record);
//     the chunk's time range is its messages'; Schemas before the Channels that use them,
//     Channels before their messages; then Data End with the CRC of every byte before it;
//   - the Footer's summary_start just after Data End, its CRC over the summary;
//   - the summary grouped by opcode, every Schema and Channel of the data section repeated
//     byte for byte, Statistics (after the Channels) that match what was counted, one Chunk
//     Index per chunk with its offset, length, time range, message index offsets and
//     lengths, and Summary Offsets that point at each group exactly.
// `cut` reads only the data section of a file that was not closed (as a crash leaves it):
// the complete chunks and their indexes, and stops at the first incomplete record.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace craneassist::record::test {

struct CheckedSchema {
  std::uint16_t id = 0;
  std::string name, encoding, data;
};

struct CheckedChannel {
  std::uint16_t id = 0, schema_id = 0;
  std::string topic, message_encoding;
  std::map<std::string, std::string> metadata;
};

struct CheckedMessage {
  std::uint16_t channel_id = 0;
  std::uint32_t sequence = 0;
  std::uint64_t log_time_ns = 0, publish_time_ns = 0;
  std::string data;
};

struct CheckedChunk {
  std::uint64_t offset = 0, records_size = 0, start_ns = 0, end_ns = 0;
  std::size_t messages = 0;
};

struct CheckedStatistics {
  std::uint64_t message_count = 0, start_ns = 0, end_ns = 0;
  std::uint16_t schema_count = 0;
  std::uint32_t channel_count = 0, chunk_count = 0;
  std::map<std::uint16_t, std::uint64_t> channel_message_counts;
};

struct CheckedMcap {
  std::string profile, library;
  std::map<std::uint16_t, CheckedSchema> schemas;    // as the data section defines them
  std::map<std::uint16_t, CheckedChannel> channels;  // as the data section defines them
  std::size_t schema_records = 0;                    // Schema records in the data section
  std::vector<CheckedMessage> messages;              // in file order
  std::vector<CheckedChunk> chunks;
  CheckedStatistics statistics;  // complete files only
  bool complete = false;         // a Footer and the closing magic were read
};

enum class Completeness { complete, cut };

CheckedMcap checkMcap(const std::string& bytes, Completeness completeness = Completeness::complete);
CheckedMcap checkMcapFile(const std::string& path, Completeness completeness = Completeness::complete);

}  // namespace craneassist::record::test
