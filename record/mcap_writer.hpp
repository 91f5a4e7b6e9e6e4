// One MCAP file (the Foxglove recording format, https://mcap.dev/spec), written from the
// start to the end in one pass: not thread-safe, one owner (the Recorder's writer thread).
//
// Layout of every file it writes (an *indexed* MCAP):
//   magic, Header,
//   Chunk, its Message Index records (one per channel with messages in the chunk), Chunk, ...
//   Data End (CRC of every byte before it),
//   summary: Schema..., Channel..., Statistics, Chunk Index... (grouped by opcode),
//   Summary Offset (one per group), Footer (CRC of the summary and the footer's fields), magic.
// Chunks are uncompressed (compression ""), each closed once its records reach
// kChunkBytes, by flushChunk() or by close(). A Schema and a Channel record go into the
// open chunk when they are added, so every chunk after them can be read by a reader that
// has seen the chunks before it (a stream reader of a file cut short by a crash), and they
// are repeated in the summary for indexed readers.
//
// Invariants: bytes() is the file's size so far (everything before the open chunk is in the
// file); a channel's messages carry the sequence numbers 1, 2, 3, ... in the order written
// (0 is MCAP's "no sequence").
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace craneassist::record {

// One channel: a topic, its schema and how its messages are encoded. An empty
// schema_encoding with an empty schema_name and schema_text means "no schema" (schema id 0).
struct ChannelSpec {
  std::string topic;
  std::string schema_name;
  std::string schema_text;
  std::string message_encoding = "json";
  std::string schema_encoding = "jsonschema";
  std::map<std::string, std::string> metadata;
};

class McapWriter {
 public:
  // A chunk is closed once its records reach this size (1 MiB): large enough that the
  // index costs a few hundred bytes per MiB, small enough that a reader seeking to one
  // time reads little more than it needs and that a crash loses at most one chunk.
  static constexpr std::size_t kChunkBytes = std::size_t{1} << 20;

  // Creates (truncates) the file and writes the magic and the Header; throws
  // std::runtime_error naming the path when it cannot.
  explicit McapWriter(const std::string& path, const std::string& profile = "",
                      const std::string& library = "craneassist");
  // Closes the file as close() does; never throws (a failure goes to stderr).
  ~McapWriter();
  McapWriter(const McapWriter&) = delete;
  McapWriter& operator=(const McapWriter&) = delete;

  // The id of the schema (name, encoding, text), writing it the first time it is seen;
  // 0 (no schema) when all three are empty.
  std::uint16_t addSchema(const std::string& name, const std::string& encoding, const std::string& text);
  // A new channel (ids 1, 2, ...), its schema written once per distinct schema.
  std::uint16_t addChannel(const ChannelSpec& spec);

  // One message on a channel returned by addChannel(); std::invalid_argument for another
  // id. Write errors throw std::runtime_error naming the file; the writer is then failed:
  // every later call throws and close() only releases the file.
  void write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns, std::string_view data);

  // Writes the open chunk (if it holds any record) and its Message Index records now.
  void flushChunk();
  // The last chunk, Data End, the summary, the Footer and the closing magic; then the file
  // is closed. Idempotent. Throws std::runtime_error naming the file on a write error.
  void close();

  const std::string& path() const { return path_; }
  bool isOpen() const { return fd_ >= 0; }
  std::uint64_t bytes() const { return file_bytes_; }           // the file's size so far
  std::uint64_t bufferedBytes() const { return chunk_.size(); }  // the open chunk's records
  std::uint64_t messages() const { return message_count_; }

 private:
  // A schema or channel keeps its serialised record: the summary repeats it byte for byte.
  struct Schema {
    std::uint16_t id;
    std::string name, encoding, text;
    std::string record;
  };
  struct Channel {
    std::uint16_t id;
    std::string record;
    std::uint32_t sequence = 0;  // of its last message
    std::uint64_t messages = 0;
  };
  struct MessageIndexEntry {
    std::uint64_t log_time_ns, offset;  // offset: of the Message record in the chunk's records
  };
  struct ChunkIndex {
    std::uint64_t start_ns, end_ns, offset, length;
    std::map<std::uint16_t, std::uint64_t> message_index_offsets;
    std::uint64_t message_index_length, records_size;
  };

  void emit(std::string_view bytes);  // to the file; throws naming it
  void failIfUnusable() const;

  std::string path_;
  int fd_ = -1;
  bool failed_ = false;
  std::uint64_t file_bytes_ = 0;
  std::uint32_t crc_ = 0;  // zlib CRC-32 of every byte in the file (the data section's until Data End)

  std::vector<Schema> schemas_;    // schemas_[i].id == i + 1
  std::vector<Channel> channels_;  // channels_[i].id == i + 1

  // The open chunk: its records, its messages' time range and, per channel, where its
  // messages are in `chunk_`.
  std::string chunk_;
  std::uint64_t chunk_start_ns_ = 0, chunk_end_ns_ = 0;
  bool chunk_has_messages_ = false;
  std::map<std::uint16_t, std::vector<MessageIndexEntry>> chunk_message_index_;

  std::vector<ChunkIndex> chunk_indexes_;
  std::uint64_t message_count_ = 0;
  std::uint64_t start_ns_ = 0, end_ns_ = 0;  // of every message written (0, 0 while none)
};

}  // namespace craneassist::record
