#include "record/mcap_writer.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <iostream>
#include <limits>
#include <stdexcept>

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

namespace craneassist::record {

namespace {

// The opcodes this writer emits (MCAP spec, "Records").
enum class Opcode : std::uint8_t {
  header = 0x01,
  footer = 0x02,
  schema = 0x03,
  channel = 0x04,
  message = 0x05,
  chunk = 0x06,
  message_index = 0x07,
  chunk_index = 0x08,
  statistics = 0x0B,
  summary_offset = 0x0E,
  data_end = 0x0F,
};

constexpr std::string_view kMagic{"\x89MCAP0\r\n", 8};
constexpr std::size_t kRecordPrefix = 1 + 8;  // opcode, content length

// Little-endian serialisation into a byte string, as the spec's "Serialization" section
// defines the types.
class Bytes {
 public:
  explicit Bytes(std::string& out) : out_(out) {}
  void u8(std::uint8_t v) { out_.push_back(static_cast<char>(v)); }
  void u16(std::uint16_t v) { little(v, 2); }
  void u32(std::uint32_t v) { little(v, 4); }
  void u64(std::uint64_t v) { little(v, 8); }
  void raw(std::string_view s) { out_.append(s); }
  void string(std::string_view s) {
    u32(length32(s.size(), "a string"));
    raw(s);
  }
  void stringMap(const std::map<std::string, std::string>& m) {
    std::size_t size = 0;
    for (const auto& [k, v] : m) size += 8 + k.size() + v.size();
    u32(length32(size, "a map"));
    for (const auto& [k, v] : m) {
      string(k);
      string(v);
    }
  }
  template <class Value>
  void idMap(const std::map<std::uint16_t, Value>& m) {  // Map<uint16, uint64>
    u32(length32(m.size() * 10, "a map"));
    for (const auto& [k, v] : m) {
      u16(k);
      u64(v);
    }
  }
  // A record's opcode and content length, then the caller writes `content_length` bytes.
  void recordPrefix(Opcode op, std::uint64_t content_length) {
    u8(static_cast<std::uint8_t>(op));
    u64(content_length);
  }

  static std::uint32_t length32(std::size_t n, const char* what) {
    if (n > std::numeric_limits<std::uint32_t>::max()) {
      throw std::invalid_argument(std::string("mcap: ") + what + " longer than 4 GiB");
    }
    return static_cast<std::uint32_t>(n);
  }

 private:
  void little(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  }
  std::string& out_;
};

// A record whose content is built first: opcode, length, content.
std::string record(Opcode op, const std::string& content) {
  std::string out;
  out.reserve(kRecordPrefix + content.size());
  Bytes b(out);
  b.recordPrefix(op, content.size());
  b.raw(content);
  return out;
}

std::uint32_t crc32Update(std::uint32_t crc, std::string_view bytes) {
  // zlib takes uInt lengths; feed it in slices below 4 GiB.
  while (!bytes.empty()) {
    const std::size_t n = std::min<std::size_t>(bytes.size(), std::size_t{1} << 30);
    crc = static_cast<std::uint32_t>(::crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(n)));
    bytes.remove_prefix(n);
  }
  return crc;
}

}  // namespace

McapWriter::McapWriter(const std::string& path, const std::string& profile, const std::string& library) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error("mcap file '" + path + "': cannot create: " + std::strerror(errno));
  std::string content;
  Bytes b(content);
  b.string(profile);
  b.string(library);
  try {
    emit(kMagic);
    emit(record(Opcode::header, content));
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
}

McapWriter::~McapWriter() {
  try {
    close();
  } catch (const std::exception& e) {
    std::cerr << e.what() << '\n';
  }
  if (fd_ >= 0) ::close(fd_);
}

void McapWriter::emit(std::string_view bytes) {
  const std::string_view all = bytes;
  while (!bytes.empty()) {
    const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      failed_ = true;
      const int error = n < 0 ? errno : ENOSPC;
      throw std::runtime_error("mcap file '" + path_ + "': cannot write at byte " +
                               std::to_string(file_bytes_ + (all.size() - bytes.size())) + ": " + std::strerror(error));
    }
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
  crc_ = crc32Update(crc_, all);
  file_bytes_ += all.size();
}

void McapWriter::failIfUnusable() const {
  if (failed_) throw std::runtime_error("mcap file '" + path_ + "': unusable after a write error");
  if (fd_ < 0) throw std::runtime_error("mcap file '" + path_ + "': already closed");
}

std::uint16_t McapWriter::addSchema(const std::string& name, const std::string& encoding, const std::string& text) {
  failIfUnusable();
  if (name.empty() && encoding.empty() && text.empty()) return 0;
  for (const Schema& s : schemas_) {
    if (s.name == name && s.encoding == encoding && s.text == text) return s.id;
  }
  if (schemas_.size() >= std::numeric_limits<std::uint16_t>::max()) {
    throw std::invalid_argument("mcap file '" + path_ + "': more than 65535 schemas");
  }
  Schema s{static_cast<std::uint16_t>(schemas_.size() + 1), name, encoding, text, {}};
  std::string content;
  Bytes b(content);
  b.u16(s.id);
  b.string(s.name);
  b.string(s.encoding);
  b.u32(Bytes::length32(s.text.size(), "a schema"));
  b.raw(s.text);
  s.record = record(Opcode::schema, content);
  chunk_ += s.record;
  schemas_.push_back(std::move(s));
  return schemas_.back().id;
}

std::uint16_t McapWriter::addChannel(const ChannelSpec& spec) {
  failIfUnusable();
  if (channels_.size() >= std::numeric_limits<std::uint16_t>::max()) {
    throw std::invalid_argument("mcap file '" + path_ + "': more than 65535 channels");
  }
  const std::uint16_t schema_id = addSchema(spec.schema_name, spec.schema_encoding, spec.schema_text);
  Channel c{static_cast<std::uint16_t>(channels_.size() + 1), {}};
  std::string content;
  Bytes b(content);
  b.u16(c.id);
  b.u16(schema_id);
  b.string(spec.topic);
  b.string(spec.message_encoding);
  b.stringMap(spec.metadata);
  c.record = record(Opcode::channel, content);
  chunk_ += c.record;
  channels_.push_back(std::move(c));
  return channels_.back().id;
}

void McapWriter::write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                       std::string_view data) {
  failIfUnusable();
  if (channel_id == 0 || channel_id > channels_.size()) {
    throw std::invalid_argument("mcap file '" + path_ + "': no channel " + std::to_string(channel_id));
  }
  Channel& channel = channels_[channel_id - 1];
  ++channel.sequence;
  ++channel.messages;

  const std::uint64_t offset = chunk_.size();
  Bytes b(chunk_);
  b.recordPrefix(Opcode::message, 2 + 4 + 8 + 8 + data.size());
  b.u16(channel_id);
  b.u32(channel.sequence);
  b.u64(log_time_ns);
  b.u64(publish_time_ns);
  b.raw(data);
  chunk_message_index_[channel_id].push_back({log_time_ns, offset});

  if (!chunk_has_messages_) {
    chunk_start_ns_ = chunk_end_ns_ = log_time_ns;
    chunk_has_messages_ = true;
  }
  chunk_start_ns_ = std::min(chunk_start_ns_, log_time_ns);
  chunk_end_ns_ = std::max(chunk_end_ns_, log_time_ns);
  if (message_count_ == 0) start_ns_ = end_ns_ = log_time_ns;
  start_ns_ = std::min(start_ns_, log_time_ns);
  end_ns_ = std::max(end_ns_, log_time_ns);
  ++message_count_;

  if (chunk_.size() >= kChunkBytes) flushChunk();
}

void McapWriter::flushChunk() {
  failIfUnusable();
  if (chunk_.empty()) return;

  ChunkIndex index{};
  index.start_ns = chunk_has_messages_ ? chunk_start_ns_ : 0;
  index.end_ns = chunk_has_messages_ ? chunk_end_ns_ : 0;
  index.offset = file_bytes_;
  index.records_size = chunk_.size();

  // Chunk: start, end, uncompressed size, uncompressed CRC, compression (""), records.
  const std::uint64_t content_length = 8 + 8 + 8 + 4 + 4 + 8 + chunk_.size();
  std::string head;
  Bytes b(head);
  b.recordPrefix(Opcode::chunk, content_length);
  b.u64(index.start_ns);
  b.u64(index.end_ns);
  b.u64(chunk_.size());
  b.u32(crc32Update(0, chunk_));
  b.string("");
  b.u64(chunk_.size());
  emit(head);
  emit(chunk_);
  index.length = kRecordPrefix + content_length;

  // Its Message Index records, contiguous right after it (readers read them as one range).
  std::string indexes;
  for (const auto& [channel_id, entries] : chunk_message_index_) {
    index.message_index_offsets[channel_id] = file_bytes_ + indexes.size();
    Bytes m(indexes);
    m.recordPrefix(Opcode::message_index, 2 + 4 + entries.size() * 16);
    m.u16(channel_id);
    m.u32(Bytes::length32(entries.size() * 16, "a message index"));
    for (const MessageIndexEntry& e : entries) {
      m.u64(e.log_time_ns);
      m.u64(e.offset);
    }
  }
  index.message_index_length = indexes.size();
  emit(indexes);

  chunk_indexes_.push_back(std::move(index));
  chunk_.clear();
  chunk_message_index_.clear();
  chunk_has_messages_ = false;
  chunk_start_ns_ = chunk_end_ns_ = 0;
}

void McapWriter::close() {
  if (fd_ < 0) return;
  if (failed_) {
    ::close(fd_);
    fd_ = -1;
    return;
  }
  flushChunk();

  {
    std::string content;
    Bytes(content).u32(crc_);  // every byte before the Data End record
    emit(record(Opcode::data_end, content));
  }

  // The summary, grouped by opcode; each group's place goes into a Summary Offset record.
  const std::uint64_t summary_start = file_bytes_;
  std::string summary;
  struct Group {
    Opcode op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](Opcode op, auto&& write_records) {
    const std::size_t before = summary.size();
    write_records();
    if (summary.size() > before) groups.push_back({op, summary_start + before, summary.size() - before});
  };
  group(Opcode::schema, [&] {
    for (const Schema& sc : schemas_) summary += sc.record;
  });
  group(Opcode::channel, [&] {
    for (const Channel& c : channels_) summary += c.record;
  });
  group(Opcode::statistics, [&] {
    std::string content;
    Bytes b(content);
    b.u64(message_count_);
    b.u16(static_cast<std::uint16_t>(schemas_.size()));
    b.u32(static_cast<std::uint32_t>(channels_.size()));
    b.u32(0);  // attachments
    b.u32(0);  // metadata
    b.u32(static_cast<std::uint32_t>(chunk_indexes_.size()));
    b.u64(start_ns_);
    b.u64(end_ns_);
    std::map<std::uint16_t, std::uint64_t> counts;
    for (const Channel& c : channels_) counts[c.id] = c.messages;
    b.idMap(counts);
    summary += record(Opcode::statistics, content);
  });
  group(Opcode::chunk_index, [&] {
    for (const ChunkIndex& ci : chunk_indexes_) {
      std::string content;
      Bytes b(content);
      b.u64(ci.start_ns);
      b.u64(ci.end_ns);
      b.u64(ci.offset);
      b.u64(ci.length);
      b.idMap(ci.message_index_offsets);
      b.u64(ci.message_index_length);
      b.string("");
      b.u64(ci.records_size);  // compressed size: the same, uncompressed
      b.u64(ci.records_size);
      summary += record(Opcode::chunk_index, content);
    }
  });

  const std::uint64_t summary_offset_start = summary_start + summary.size();
  for (const Group& g : groups) {
    std::string content;
    Bytes b(content);
    b.u8(static_cast<std::uint8_t>(g.op));
    b.u64(g.start);
    b.u64(g.length);
    summary += record(Opcode::summary_offset, content);
  }

  // Footer: its CRC covers the summary and the footer's own bytes up to the CRC field.
  {
    Bytes b(summary);
    b.recordPrefix(Opcode::footer, 8 + 8 + 4);
    b.u64(summary_start);
    b.u64(summary_offset_start);
    b.u32(crc32Update(0, summary));
    b.raw(kMagic);
  }
  emit(summary);

  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) {
    failed_ = true;
    throw std::runtime_error("mcap file '" + path_ + "': cannot close: " + std::strerror(errno));
  }
}

}  // namespace craneassist::record
