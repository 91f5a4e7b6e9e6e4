#include "record/test/mcap_check.hpp"

#include <algorithm>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include <zlib.h>

namespace craneassist::record::test {

namespace {

constexpr std::string_view kMagic{"\x89MCAP0\r\n", 8};
constexpr std::uint8_t kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05,
                       kChunk = 0x06, kMessageIndex = 0x07, kChunkIndex = 0x08, kStatistics = 0x0B,
                       kSummaryOffset = 0x0E, kDataEnd = 0x0F;
constexpr std::uint64_t kFooterRecordLength = 1 + 8 + 8 + 8 + 4;

[[noreturn]] void fail(std::uint64_t at, const std::string& what) {
  throw std::runtime_error("mcap check: at byte " + std::to_string(at) + ": " + what);
}

std::uint32_t crc(std::string_view bytes) {
  return static_cast<std::uint32_t>(
      ::crc32(0, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size())));
}

// Reads little-endian fields from `bytes`, `base` being the offset of bytes[0] in the file
// (for the messages).
class Cursor {
 public:
  Cursor(std::string_view bytes, std::uint64_t base) : bytes_(bytes), base_(base) {}
  std::uint64_t at() const { return base_ + pos_; }
  std::size_t pos() const { return pos_; }
  std::size_t left() const { return bytes_.size() - pos_; }
  bool done() const { return pos_ == bytes_.size(); }

  std::uint64_t uint(int n) {
    need(n);
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= std::uint64_t(static_cast<unsigned char>(bytes_[pos_ + i])) << (8 * i);
    pos_ += n;
    return v;
  }
  std::uint8_t u8() { return static_cast<std::uint8_t>(uint(1)); }
  std::uint16_t u16() { return static_cast<std::uint16_t>(uint(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(uint(4)); }
  std::uint64_t u64() { return uint(8); }
  std::string_view take(std::uint64_t n) {
    need(n);
    const std::string_view s = bytes_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  std::string string() { return std::string(take(u32())); }
  std::map<std::string, std::string> stringMap() {
    Cursor m(take(u32()), at());
    std::map<std::string, std::string> out;
    while (!m.done()) {
      std::string k = m.string();
      if (!out.emplace(k, m.string()).second) fail(m.at(), "duplicate map key '" + k + "'");
    }
    return out;
  }
  std::map<std::uint16_t, std::uint64_t> idMap() {
    const std::uint64_t start = at();
    Cursor m(take(u32()), start + 4);
    if (m.left() % 10 != 0) fail(start, "a Map<uint16, uint64> of " + std::to_string(m.left()) + " bytes");
    std::map<std::uint16_t, std::uint64_t> out;
    while (!m.done()) {
      const std::uint16_t k = m.u16();
      if (!out.emplace(k, m.u64()).second) fail(m.at(), "duplicate map key " + std::to_string(k));
    }
    return out;
  }

  void need(std::uint64_t n) const {
    if (n > left()) fail(at(), "needs " + std::to_string(n) + " bytes, " + std::to_string(left()) + " left");
  }

 private:
  std::string_view bytes_;
  std::uint64_t base_;
  std::size_t pos_ = 0;
};

struct Record {
  std::uint8_t op;
  std::uint64_t offset;    // of the opcode in the file
  std::uint64_t length;    // of the whole record
  std::string_view content;
};

// The next record at c, or nothing when `allow_cut` and the record does not fit.
std::optional<Record> nextRecord(Cursor& c, bool allow_cut = false) {
  if (allow_cut && c.left() < 9) return std::nullopt;
  const std::uint64_t offset = c.at();
  const std::uint8_t op = c.u8();
  const std::uint64_t length = c.u64();
  if (op == 0) fail(offset, "opcode 0");
  if (allow_cut && length > c.left()) return std::nullopt;
  return Record{op, offset, 9 + length, c.take(length)};
}

struct ChunkIndexSeen {
  std::uint64_t start_ns, end_ns, offset, length;
  std::map<std::uint16_t, std::uint64_t> message_index_offsets;
  std::uint64_t message_index_length, records_size;
  bool operator==(const ChunkIndexSeen&) const = default;
};

class Checker {
 public:
  Checker(const std::string& bytes, Completeness completeness) : file_(bytes), cut_(completeness == Completeness::cut) {}

  CheckedMcap run() {
    if (file_.size() < kMagic.size() || file_.substr(0, kMagic.size()) != kMagic) fail(0, "no leading magic");
    Cursor c(file_.substr(kMagic.size()), kMagic.size());
    const auto header = nextRecord(c, cut_);
    if (!header) return std::move(out_);
    if (header->op != kHeader) fail(header->offset, "the first record is not a Header");
    Cursor h(header->content, header->offset + 9);
    out_.profile = h.string();
    out_.library = h.string();

    dataSection(c);
    if (cut_) return std::move(out_);
    summary(c);
    out_.complete = true;
    return std::move(out_);
  }

 private:
  void dataSection(Cursor& c) {
    for (;;) {
      const auto r = nextRecord(c, cut_);
      if (!r) return;  // a cut file ends here
      if (r->op == kDataEnd) {
        Cursor d(r->content, r->offset + 9);
        const std::uint32_t stored = d.u32();
        if (stored != crc(file_.substr(0, r->offset))) fail(r->offset, "Data End's CRC does not match the data section");
        data_end_ = r->offset;
        return;
      }
      if (r->op == kMessageIndex) fail(r->offset, "a Message Index that follows no chunk's message indexes");
      if (r->op != kChunk) fail(r->offset, "opcode " + std::to_string(r->op) + " in the data section (this writer puts everything in chunks)");
      if (!chunk(c, *r) && cut_) return;
    }
  }

  // One chunk and the Message Index records after it; false when a cut file ends in them.
  bool chunk(Cursor& c, const Record& r) {
    Cursor k(r.content, r.offset + 9);
    ChunkIndexSeen seen{};
    seen.offset = r.offset;
    seen.length = r.length;
    seen.start_ns = k.u64();
    seen.end_ns = k.u64();
    const std::uint64_t uncompressed_size = k.u64();
    const std::uint32_t uncompressed_crc = k.u32();
    const std::string compression = k.string();
    if (!compression.empty()) fail(r.offset, "chunk compression '" + compression + "', expected none");
    const std::uint64_t records_size = k.u64();
    const std::uint64_t records_at = k.at();
    const std::string_view records = k.take(records_size);
    if (!k.done()) fail(k.at(), "bytes after a chunk's records");
    if (records_size != uncompressed_size) fail(r.offset, "chunk uncompressed_size differs from its records' size");
    if (uncompressed_crc == 0 || uncompressed_crc != crc(records)) fail(r.offset, "chunk CRC does not match its records");
    seen.records_size = records_size;

    // The chunk's records; messages by channel as (log time, offset in the records).
    std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> by_channel;
    std::optional<std::uint64_t> first_ns, last_ns;
    std::size_t messages = 0;
    Cursor in(records, records_at);
    while (!in.done()) {
      const std::uint64_t offset_in_chunk = in.pos();
      const Record rec = *nextRecord(in);
      Cursor f(rec.content, rec.offset + 9);
      if (rec.op == kSchema) {
        CheckedSchema s;
        s.id = f.u16();
        s.name = f.string();
        s.encoding = f.string();
        s.data = std::string(f.take(f.u32()));
        if (s.id == 0) fail(rec.offset, "schema id 0");
        define(schema_records_, s.id, rec.content, rec.offset, "schema");
        out_.schemas[s.id] = s;
        ++out_.schema_records;
      } else if (rec.op == kChannel) {
        CheckedChannel ch;
        ch.id = f.u16();
        ch.schema_id = f.u16();
        ch.topic = f.string();
        ch.message_encoding = f.string();
        ch.metadata = f.stringMap();
        if (ch.schema_id != 0 && !schema_records_.count(ch.schema_id)) {
          fail(rec.offset, "channel " + std::to_string(ch.id) + " before its schema " + std::to_string(ch.schema_id));
        }
        define(channel_records_, ch.id, rec.content, rec.offset, "channel");
        out_.channels[ch.id] = ch;
      } else if (rec.op == kMessage) {
        CheckedMessage m;
        m.channel_id = f.u16();
        m.sequence = f.u32();
        m.log_time_ns = f.u64();
        m.publish_time_ns = f.u64();
        m.data = std::string(f.take(f.left()));
        if (!channel_records_.count(m.channel_id)) fail(rec.offset, "a message on channel " + std::to_string(m.channel_id) + " before its Channel");
        by_channel[m.channel_id].emplace_back(m.log_time_ns, offset_in_chunk);
        first_ns = std::min(first_ns.value_or(m.log_time_ns), m.log_time_ns);
        last_ns = std::max(last_ns.value_or(m.log_time_ns), m.log_time_ns);
        ++messages;
        out_.messages.push_back(std::move(m));
        ++channel_counts_[out_.messages.back().channel_id];
        all_first_ns_ = std::min(all_first_ns_.value_or(*first_ns), *first_ns);
        all_last_ns_ = std::max(all_last_ns_.value_or(*last_ns), *last_ns);
      } else {
        fail(rec.offset, "opcode " + std::to_string(rec.op) + " inside a chunk");
      }
    }
    if (seen.start_ns != first_ns.value_or(0) || seen.end_ns != last_ns.value_or(0)) {
      fail(r.offset, "chunk time range [" + std::to_string(seen.start_ns) + ", " + std::to_string(seen.end_ns) +
                         "] is not its messages'");
    }

    // Its message indexes: exactly one per channel with messages, and exactly its messages.
    const std::uint64_t indexes_start = c.at();
    std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> indexed;
    while (!c.done()) {
      Cursor peek = c;
      if (peek.u8() != kMessageIndex) break;
      const auto mi = nextRecord(c, cut_);
      if (!mi) return false;
      Cursor f(mi->content, mi->offset + 9);
      const std::uint16_t channel = f.u16();
      Cursor entries(f.take(f.u32()), f.at());
      if (!f.done()) fail(f.at(), "bytes after a message index's entries");
      if (indexed.count(channel)) fail(mi->offset, "a second message index for channel " + std::to_string(channel));
      auto& list = indexed[channel];
      while (!entries.done()) {
        const std::uint64_t t = entries.u64();
        list.emplace_back(t, entries.u64());
      }
      seen.message_index_offsets[channel] = mi->offset;
    }
    if (indexed != by_channel) fail(indexes_start, "the message indexes after the chunk at " + std::to_string(r.offset) +
                                                      " do not list exactly its messages");
    seen.message_index_length = c.at() - indexes_start;
    chunks_.push_back(seen);
    out_.chunks.push_back({r.offset, records_size, seen.start_ns, seen.end_ns, messages});
    return true;
  }

  // A schema's or channel's id is defined once, or again with identical content.
  static void define(std::map<std::uint16_t, std::string>& defined, std::uint16_t id, std::string_view content,
                     std::uint64_t at, const char* what) {
    const auto [it, added] = defined.emplace(id, std::string(content));
    if (!added && it->second != content) fail(at, std::string(what) + " " + std::to_string(id) + " defined twice, differently");
  }

  void summary(Cursor& c) {
    if (!data_end_) fail(c.at(), "no Data End");
    if (file_.size() < kMagic.size() * 2 + kFooterRecordLength) fail(0, "too short for a footer");
    const std::uint64_t footer_at = file_.size() - kMagic.size() - kFooterRecordLength;
    if (file_.substr(file_.size() - kMagic.size()) != kMagic) fail(file_.size() - kMagic.size(), "no closing magic");
    Cursor f(file_.substr(footer_at, kFooterRecordLength), footer_at);
    if (f.u8() != kFooter || f.u64() != 20) fail(footer_at, "no Footer record of 20 bytes before the closing magic");
    const std::uint64_t summary_start = f.u64(), summary_offset_start = f.u64();
    const std::uint32_t summary_crc = f.u32();
    const std::uint64_t expected_start = *data_end_ + 9 + 4;
    if (summary_start != expected_start) fail(footer_at, "summary_start " + std::to_string(summary_start) + ", the summary is at " + std::to_string(expected_start));
    if (c.at() != summary_start) fail(c.at(), "Data End is not followed by the summary");
    if (summary_offset_start < summary_start || summary_offset_start > footer_at) fail(footer_at, "summary_offset_start out of the file's summary");
    if (summary_crc != crc(file_.substr(summary_start, footer_at + 1 + 8 + 16 - summary_start))) {
      fail(footer_at, "the Footer's summary CRC does not match");
    }

    // The summary's records, grouped by opcode.
    struct Group {
      std::uint64_t start, length;
    };
    std::map<std::uint8_t, Group> groups;
    std::optional<std::uint8_t> last_op;
    std::map<std::uint16_t, std::string> schemas, channels;
    std::vector<ChunkIndexSeen> chunk_indexes;
    bool statistics = false;
    Cursor s(file_.substr(summary_start, summary_offset_start - summary_start), summary_start);
    while (!s.done()) {
      const Record r = *nextRecord(s);
      if (r.op != last_op) {
        if (groups.count(r.op)) fail(r.offset, "summary records of opcode " + std::to_string(r.op) + " not grouped");
        groups[r.op] = {r.offset, 0};
        last_op = r.op;
      }
      groups[r.op].length += r.length;
      Cursor f(r.content, r.offset + 9);
      if (r.op == kSchema) {
        schemas[f.u16()] = std::string(r.content);
      } else if (r.op == kChannel) {
        if (statistics) fail(r.offset, "a Channel after the Statistics");
        channels[f.u16()] = std::string(r.content);
      } else if (r.op == kStatistics) {
        if (statistics) fail(r.offset, "a second Statistics record");
        statistics = true;
        CheckedStatistics& st = out_.statistics;
        st.message_count = f.u64();
        st.schema_count = f.u16();
        st.channel_count = f.u32();
        if (f.u32() != 0 || f.u32() != 0) fail(r.offset, "attachments or metadata counted, but none were written");
        st.chunk_count = f.u32();
        st.start_ns = f.u64();
        st.end_ns = f.u64();
        st.channel_message_counts = f.idMap();
      } else if (r.op == kChunkIndex) {
        ChunkIndexSeen ci{};
        ci.start_ns = f.u64();
        ci.end_ns = f.u64();
        ci.offset = f.u64();
        ci.length = f.u64();
        ci.message_index_offsets = f.idMap();
        ci.message_index_length = f.u64();
        if (f.string() != "") fail(r.offset, "a chunk index with compression");
        const std::uint64_t compressed = f.u64();
        ci.records_size = f.u64();
        if (compressed != ci.records_size) fail(r.offset, "compressed and uncompressed sizes differ, uncompressed");
        chunk_indexes.push_back(ci);
      } else {
        fail(r.offset, "opcode " + std::to_string(r.op) + " in the summary");
      }
    }
    if (schemas != schema_records_) fail(summary_start, "the summary's schemas are not the data section's");
    if (channels != channel_records_) fail(summary_start, "the summary's channels are not the data section's");
    if (chunk_indexes != chunks_) fail(summary_start, "the chunk indexes do not describe the chunks as they are in the file");
    if (!statistics) fail(summary_start, "no Statistics");
    const CheckedStatistics& st = out_.statistics;
    if (st.message_count != out_.messages.size() || st.schema_count != schema_records_.size() ||
        st.channel_count != channel_records_.size() || st.chunk_count != chunks_.size() ||
        st.start_ns != all_first_ns_.value_or(0) || st.end_ns != all_last_ns_.value_or(0)) {
      fail(summary_start, "the Statistics do not match the file's messages, schemas, channels or chunks");
    }
    for (const auto& [channel, count] : st.channel_message_counts) {
      if (!channel_records_.count(channel)) fail(summary_start, "Statistics count an unknown channel");
      const auto it = channel_counts_.find(channel);
      if ((it == channel_counts_.end() ? 0 : it->second) != count) fail(summary_start, "Statistics miscount channel " + std::to_string(channel));
    }
    for (const auto& [channel, count] : channel_counts_) {
      if (!st.channel_message_counts.count(channel)) fail(summary_start, "Statistics lack channel " + std::to_string(channel));
    }

    // Summary Offsets: one per group, each exactly the group.
    Cursor so(file_.substr(summary_offset_start, footer_at - summary_offset_start), summary_offset_start);
    std::map<std::uint8_t, Group> pointed;
    while (!so.done()) {
      const Record r = *nextRecord(so);
      if (r.op != kSummaryOffset) fail(r.offset, "opcode " + std::to_string(r.op) + " in the summary offset section");
      Cursor f(r.content, r.offset + 9);
      const std::uint8_t op = f.u8();
      const Group g{f.u64(), f.u64()};
      if (!pointed.emplace(op, g).second) fail(r.offset, "two summary offsets for opcode " + std::to_string(op));
    }
    if (pointed.size() != groups.size()) fail(summary_offset_start, "not one summary offset per summary group");
    for (const auto& [op, g] : groups) {
      const auto it = pointed.find(op);
      if (it == pointed.end() || it->second.start != g.start || it->second.length != g.length) {
        fail(summary_offset_start, "the summary offset of opcode " + std::to_string(op) + " does not point at its group");
      }
    }
  }

  const std::string_view file_;
  const bool cut_;
  CheckedMcap out_;
  std::map<std::uint16_t, std::string> schema_records_, channel_records_;  // id -> record content
  std::map<std::uint16_t, std::uint64_t> channel_counts_;
  std::vector<ChunkIndexSeen> chunks_;
  std::optional<std::uint64_t> data_end_, all_first_ns_, all_last_ns_;
};

}  // namespace

CheckedMcap checkMcap(const std::string& bytes, Completeness completeness) { return Checker(bytes, completeness).run(); }

CheckedMcap checkMcapFile(const std::string& path, Completeness completeness) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("mcap check: cannot open '" + path + "'");
  std::ostringstream bytes;
  bytes << in.rdbuf();
  try {
    return checkMcap(bytes.str(), completeness);
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

}  // namespace craneassist::record::test
