#include "record/mcap_writer.hpp"

#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>

#include <gtest/gtest.h>

#include "record/test/mcap_check.hpp"
#include "record/test/test_files.hpp"

namespace craneassist::record {
namespace {

namespace fs = std::filesystem;
using test::checkMcap;
using test::checkMcapFile;
using test::fileBytes;
using test::freshFolder;

const char* kStatusSchema = R"({"type":"object","required":["t","state"]})";
const char* kEventSchema = R"({"type":"object","required":["kind"]})";

ChannelSpec channel(std::string topic, std::string schema_name, std::string schema_text) {
  ChannelSpec spec;
  spec.topic = std::move(topic);
  spec.schema_name = std::move(schema_name);
  spec.schema_text = std::move(schema_text);
  return spec;
}

TEST(McapWriter, ThreeChannelsMakeAnIndexedFileWhoseEveryOffsetAndCrcHolds) {
  // Two channels share the status schema, one has its own: two Schema records, three
  // Channels; messages interleaved, one written with an earlier log time than the one before.
  const fs::path file = freshFolder() / "three.mcap";
  {
    McapWriter w(file.string(), "", "craneassist-test");
    ChannelSpec status = channel("/status", "craneassist.Status", kStatusSchema);
    status.metadata = {{"rate_hz", "10"}};
    const auto a = w.addChannel(status);
    const auto b = w.addChannel(channel("/status_copy", "craneassist.Status", kStatusSchema));
    const auto c = w.addChannel(channel("/events", "craneassist.Event", kEventSchema));
    EXPECT_EQ(a, 1);
    EXPECT_EQ(b, 2);
    EXPECT_EQ(c, 3);
    w.write(a, 1000, 990, R"({"t":1,"state":"idle"})");
    w.write(c, 1500, 1500, R"({"kind":"start"})");
    w.write(a, 2000, 1990, R"({"t":2,"state":"moving"})");
    w.write(b, 1200, 1200, R"({"t":1.2,"state":"idle"})");  // earlier than the message before
    w.write(c, 3000, 3000, R"({"kind":"stop"})");
    EXPECT_EQ(w.messages(), 5u);
    w.close();
    EXPECT_EQ(w.bytes(), fs::file_size(file));
  }
  const test::CheckedMcap m = checkMcapFile(file.string());
  EXPECT_TRUE(m.complete);
  EXPECT_EQ(m.library, "craneassist-test");
  ASSERT_EQ(m.schemas.size(), 2u);
  EXPECT_EQ(m.schema_records, 2u);
  EXPECT_EQ(m.schemas.at(1).name, "craneassist.Status");
  EXPECT_EQ(m.schemas.at(1).encoding, "jsonschema");
  EXPECT_EQ(m.schemas.at(1).data, kStatusSchema);
  ASSERT_EQ(m.channels.size(), 3u);
  EXPECT_EQ(m.channels.at(1).topic, "/status");
  EXPECT_EQ(m.channels.at(1).message_encoding, "json");
  EXPECT_EQ(m.channels.at(1).metadata.at("rate_hz"), "10");
  EXPECT_EQ(m.channels.at(2).schema_id, 1);
  EXPECT_EQ(m.channels.at(3).schema_id, 2);

  ASSERT_EQ(m.messages.size(), 5u);
  // In the order written, each channel's sequence 1, 2, ...
  EXPECT_EQ(m.messages[0].channel_id, 1);
  EXPECT_EQ(m.messages[0].sequence, 1u);
  EXPECT_EQ(m.messages[0].publish_time_ns, 990u);
  EXPECT_EQ(m.messages[2].sequence, 2u);
  EXPECT_EQ(m.messages[3].channel_id, 2);
  EXPECT_EQ(m.messages[3].sequence, 1u);
  EXPECT_EQ(m.messages[4].sequence, 2u);
  EXPECT_EQ(m.messages[4].data, R"({"kind":"stop"})");

  // Counts and the time range from what this test wrote, not from the writer.
  EXPECT_EQ(m.statistics.message_count, 5u);
  EXPECT_EQ(m.statistics.channel_message_counts, (std::map<std::uint16_t, std::uint64_t>{{1, 2}, {2, 1}, {3, 2}}));
  EXPECT_EQ(m.statistics.start_ns, 1000u);
  EXPECT_EQ(m.statistics.end_ns, 3000u);
  ASSERT_EQ(m.chunks.size(), 1u);
  EXPECT_EQ(m.chunks[0].start_ns, 1000u);
  EXPECT_EQ(m.chunks[0].end_ns, 3000u);
}

TEST(McapWriter, ASchemaIsWrittenOncePerDistinctNameEncodingAndText) {
  const fs::path file = freshFolder() / "schemas.mcap";
  {
    McapWriter w(file.string());
    EXPECT_EQ(w.addSchema("s", "jsonschema", "{}"), 1);
    EXPECT_EQ(w.addSchema("s", "jsonschema", "{}"), 1);
    EXPECT_EQ(w.addSchema("s", "jsonschema", R"({"type":"object"})"), 2);  // same name, other text
    EXPECT_EQ(w.addSchema("s", "other", "{}"), 3);                         // same text, other encoding
    EXPECT_EQ(w.addSchema("", "", ""), 0);                                 // no schema
    ChannelSpec none;
    none.topic = "/raw";
    none.schema_encoding = "";
    none.message_encoding = "";
    EXPECT_EQ(w.addChannel(none), 1);
    w.addChannel(channel("/a", "s", "{}"));
    w.addChannel(channel("/b", "s", "{}"));
    w.write(1, 5, 5, "raw bytes \x01\x02");
  }
  const test::CheckedMcap m = checkMcapFile(file.string());
  EXPECT_EQ(m.schema_records, 3u);
  EXPECT_EQ(m.statistics.schema_count, 3);
  EXPECT_EQ(m.channels.at(1).schema_id, 0);
  EXPECT_EQ(m.channels.at(2).schema_id, 1);
  EXPECT_EQ(m.channels.at(3).schema_id, 1);
}

TEST(McapWriter, MessagesPastOneMebibyteGoIntoSeveralChunksEachIndexed) {
  // 3.5 MiB of 20 KiB messages on two channels: a chunk closes once its records reach
  // 1 MiB, so three full chunks and a last one, each no larger than 1 MiB plus one message.
  const fs::path file = freshFolder() / "chunks.mcap";
  const std::string payload(20 * 1024, 'x');
  const std::size_t count = (3 * 1024 + 512) / 20;
  const std::size_t message_record = 9 + 2 + 4 + 8 + 8 + payload.size();
  {
    McapWriter w(file.string());
    w.addChannel(channel("/a", "blob", "{}"));
    w.addChannel(channel("/b", "blob", "{}"));
    for (std::size_t i = 0; i < count; ++i) w.write(static_cast<std::uint16_t>(1 + i % 2), 1'000'000 * i, 1'000'000 * i, payload);
  }
  const test::CheckedMcap m = checkMcapFile(file.string());
  EXPECT_EQ(m.messages.size(), count);
  ASSERT_EQ(m.chunks.size(), 4u);
  std::size_t messages = 0;
  for (std::size_t i = 0; i < m.chunks.size(); ++i) {
    if (i + 1 < m.chunks.size()) {
      EXPECT_GE(m.chunks[i].records_size, McapWriter::kChunkBytes) << i;
    }
    EXPECT_LT(m.chunks[i].records_size, McapWriter::kChunkBytes + message_record) << i;
    // Chunks hold consecutive messages: the first's log time is the count before it.
    EXPECT_EQ(m.chunks[i].start_ns, 1'000'000 * messages) << i;
    messages += m.chunks[i].messages;
    EXPECT_EQ(m.chunks[i].end_ns, 1'000'000 * (messages - 1)) << i;
  }
  EXPECT_EQ(messages, count);
  EXPECT_EQ(m.statistics.chunk_count, 4u);
}

TEST(McapWriter, AFileWithoutMessagesIsStillAValidIndexedMcap) {
  const fs::path folder = freshFolder();
  { McapWriter w((folder / "empty.mcap").string()); }
  {
    McapWriter w((folder / "channels_only.mcap").string());
    w.addChannel(channel("/a", "s", "{}"));
  }
  const test::CheckedMcap empty = checkMcapFile((folder / "empty.mcap").string());
  EXPECT_TRUE(empty.complete);
  EXPECT_EQ(empty.chunks.size(), 0u);
  EXPECT_EQ(empty.statistics.message_count, 0u);
  const test::CheckedMcap channels_only = checkMcapFile((folder / "channels_only.mcap").string());
  EXPECT_EQ(channels_only.channels.size(), 1u);
  ASSERT_EQ(channels_only.chunks.size(), 1u);
  EXPECT_EQ(channels_only.chunks[0].start_ns, 0u);  // no messages: the spec's zero range
  EXPECT_EQ(channels_only.statistics.start_ns, 0u);
}

TEST(McapWriter, TheTestReaderRejectsAFlippedByteInAChunkOrTheSummary) {
  // The checks above are only worth something if the reader notices damage.
  const fs::path file = freshFolder() / "flip.mcap";
  {
    McapWriter w(file.string());
    w.addChannel(channel("/a", "s", "{}"));
    w.write(1, 1, 1, "0123456789abcdef");
  }
  const std::string good = fileBytes(file);
  EXPECT_NO_THROW(checkMcap(good));
  std::string bad_chunk = good;
  bad_chunk[bad_chunk.find("0123456789")] = 'X';
  EXPECT_THROW(checkMcap(bad_chunk), std::runtime_error);
  std::string bad_summary = good;
  bad_summary[bad_summary.size() - 8 - 29 - 3] ^= 0x01;  // inside the summary offsets
  EXPECT_THROW(checkMcap(bad_summary), std::runtime_error);
}

TEST(McapWriter, AFileCutAfterAChunkReadsUpToThatChunk) {
  // As a crash leaves it: flushChunk() wrote the first chunk, the second is in memory.
  const fs::path file = freshFolder() / "cut.mcap";
  std::string bytes;
  {
    McapWriter w(file.string());
    w.addChannel(channel("/a", "s", "{}"));
    w.write(1, 10, 10, "{}");
    w.write(1, 20, 20, "{}");
    w.flushChunk();
    w.write(1, 30, 30, "{}");
    bytes = fileBytes(file);
    EXPECT_EQ(bytes.size(), w.bytes());
  }
  const test::CheckedMcap m = checkMcap(bytes, test::Completeness::cut);
  EXPECT_FALSE(m.complete);
  EXPECT_EQ(m.messages.size(), 2u);
  EXPECT_EQ(checkMcapFile(file.string()).messages.size(), 3u);  // closed by the destructor
}

TEST(McapWriter, AnUnwritablePathThrowsNamingIt) {
  const fs::path folder = freshFolder();
  std::ofstream(folder / "regular_file") << "x";
  const std::string path = (folder / "regular_file" / "x.mcap").string();
  try {
    McapWriter w(path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  if (fs::exists("/dev/full")) {  // opens, but its first write fails with ENOSPC
    try {
      McapWriter w("/dev/full");
      FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("/dev/full"), std::string::npos) << e.what();
    }
  }
}

TEST(McapWriter, AFullDiskThrowsNamingTheFileAndTheDestructorDoesNot) {
  const fs::path file = freshFolder() / "full.mcap";
  const std::string payload(64 * 1024, 'y');
  test::FileSizeLimit limit(512 * 1024);
  std::optional<McapWriter> w;
  w.emplace(file.string());
  w->addChannel(channel("/a", "s", "{}"));
  std::string error;
  try {
    for (int i = 0; i < 40; ++i) w->write(1, i, i, payload);  // the first chunk (1 MiB) meets the limit
  } catch (const std::runtime_error& e) {
    error = e.what();
  }
  EXPECT_NE(error.find(file.string()), std::string::npos) << error;
  EXPECT_THROW(w->write(1, 100, 100, payload), std::runtime_error);  // failed for good
  EXPECT_NO_THROW(w->close());
  EXPECT_NO_THROW(w.reset());
}

TEST(McapWriter, AMessageOnAnUnknownChannelIsRefused) {
  McapWriter w((freshFolder() / "unknown.mcap").string());
  EXPECT_THROW(w.write(1, 0, 0, "{}"), std::invalid_argument);
  w.addChannel(channel("/a", "s", "{}"));
  EXPECT_THROW(w.write(0, 0, 0, "{}"), std::invalid_argument);
  EXPECT_THROW(w.write(2, 0, 0, "{}"), std::invalid_argument);
  EXPECT_NO_THROW(w.write(1, 0, 0, "{}"));
}

}  // namespace
}  // namespace craneassist::record
