// node web/test/mcap_read.mjs FILE.mcap [--all TOPIC]...
//
// Reads an MCAP file written by craneassist (record/) with @mcap/core, the reference
// TypeScript reader, twice: with McapIndexedReader through its summary and index (as
// Foxglove opens a file), and with McapStreamReader over the whole bytes (as a reader of a
// stream or a damaged file does). Both must see the same messages per channel; every
// message must be JSON and, on a jsonschema channel, have every top-level `required`
// property of its schema. Prints one JSON object:
//   {"file", "indexed": true, "channels": {"<topic>": {"schema", "messages", "first"}}, "messages"}
// where `first` is the channel's first message in log-time order (the indexed reader's);
// a channel named by `--all` also carries `all`, every message of it in that order.
// Any problem: a message on stderr and exit code 1.
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";

function fail(message) {
  process.stderr.write(`mcap_read: ${message}\n`);
  process.exit(1);
}

const file = process.argv[2];
const wantAll = new Set();
for (let i = 3; i < process.argv.length; i += 2) {
  if (process.argv[i] !== "--all" || i + 1 >= process.argv.length) fail("usage: node web/test/mcap_read.mjs FILE.mcap [--all TOPIC]...");
  wantAll.add(process.argv[i + 1]);
}
if (!file) fail("usage: node web/test/mcap_read.mjs FILE.mcap [--all TOPIC]...");

const decoder = new TextDecoder("utf-8", { fatal: true });

// The top-level `required` properties of each schema id, or null when not checked.
function requiredBySchema(schemasById) {
  const out = new Map();
  for (const [id, schema] of schemasById) {
    if (schema.encoding !== "jsonschema") {
      out.set(id, null);
      continue;
    }
    let parsed;
    try {
      parsed = JSON.parse(decoder.decode(schema.data));
    } catch (e) {
      fail(`${file}: schema ${id} (${schema.name}) is not JSON: ${e.message}`);
    }
    out.set(id, Array.isArray(parsed.required) ? parsed.required : []);
  }
  return out;
}

function checkMessage(where, channel, required, message) {
  let value;
  try {
    value = JSON.parse(decoder.decode(message.data));
  } catch (e) {
    fail(`${file}: ${where}: message ${message.sequence} on ${channel.topic} is not JSON: ${e.message}`);
  }
  const wanted = required.get(channel.schemaId);
  if (wanted) {
    if (value === null || typeof value !== "object" || Array.isArray(value)) {
      fail(`${file}: ${where}: message ${message.sequence} on ${channel.topic} is not an object`);
    }
    for (const key of wanted) {
      if (!(key in value)) fail(`${file}: ${where}: message ${message.sequence} on ${channel.topic} lacks required "${key}"`);
    }
  }
  return value;
}

async function readIndexed() {
  const handle = await open(file, "r");
  try {
    const { size } = await handle.stat();
    const readable = {
      size: async () => BigInt(size),
      read: async (offset, length) => {
        const buffer = new Uint8Array(Number(length));
        const { bytesRead } = await handle.read(buffer, 0, buffer.length, Number(offset));
        if (bytesRead !== buffer.length) throw new Error(`short read at ${offset}: ${bytesRead} of ${length} bytes`);
        return buffer;
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable });
    if (reader.chunkIndexes.length === 0 && (reader.statistics?.messageCount ?? 0n) !== 0n) {
      fail(`${file}: messages but no chunk index`);
    }
    const required = requiredBySchema(reader.schemasById);
    const channels = {};
    for (const channel of reader.channelsById.values()) {
      const schema = reader.schemasById.get(channel.schemaId);
      channels[channel.id] = { topic: channel.topic, schema: schema?.name ?? "", messages: 0, first: undefined,
                               all: wantAll.has(channel.topic) ? [] : undefined };
    }
    let total = 0;
    let lastLogTime = -1n;
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const channel = reader.channelsById.get(message.channelId);
      if (!channel) fail(`${file}: indexed: message on unknown channel ${message.channelId}`);
      if (message.logTime < lastLogTime) fail(`${file}: indexed: messages out of log-time order`);
      lastLogTime = message.logTime;
      const value = checkMessage("indexed", channel, required, message);
      const c = channels[message.channelId];
      if (c.messages === 0) c.first = value;
      if (c.all) c.all.push(value);
      c.messages += 1;
      total += 1;
    }
    const stats = reader.statistics;
    if (!stats) fail(`${file}: no Statistics record`);
    if (stats.messageCount !== BigInt(total)) fail(`${file}: Statistics count ${stats.messageCount} messages, the index ${total}`);
    for (const [id, count] of stats.channelMessageCounts) {
      if (count !== BigInt(channels[id]?.messages ?? -1)) fail(`${file}: Statistics count ${count} on channel ${id}, the index ${channels[id]?.messages}`);
    }
    return { channels, total };
  } finally {
    await handle.close();
  }
}

async function readStream() {
  const reader = new McapStreamReader({ validateCrcs: true });
  reader.append(await readFile(file));
  const channels = new Map();
  const schemas = new Map();
  const counts = {};
  let total = 0;
  let required = new Map();
  for (let record; (record = reader.nextRecord()); ) {
    if (record.type === "Schema") {
      schemas.set(record.id, record);
      required = requiredBySchema(schemas);
    } else if (record.type === "Channel") {
      channels.set(record.id, record);
    } else if (record.type === "Message") {
      const channel = channels.get(record.channelId);
      checkMessage("stream", channel, required, record);
      counts[record.channelId] = (counts[record.channelId] ?? 0) + 1;
      total += 1;
    }
  }
  if (!reader.done()) fail(`${file}: stream: the file ends before its footer and closing magic (${reader.bytesRemaining()} bytes left)`);
  return { counts, total };
}

try {
  const indexed = await readIndexed();
  const stream = await readStream();
  if (indexed.total !== stream.total) fail(`${file}: the indexed reader saw ${indexed.total} messages, the stream reader ${stream.total}`);
  const report = { file, indexed: true, channels: {}, messages: indexed.total };
  for (const [id, c] of Object.entries(indexed.channels)) {
    if ((stream.counts[id] ?? 0) !== c.messages) {
      fail(`${file}: ${c.topic}: the indexed reader saw ${c.messages} messages, the stream reader ${stream.counts[id] ?? 0}`);
    }
    if (c.topic in report.channels) fail(`${file}: two channels on ${c.topic}`);
    report.channels[c.topic] = { schema: c.schema, messages: c.messages, first: c.first ?? null };
    if (c.all) report.channels[c.topic].all = c.all;
  }
  process.stdout.write(`${JSON.stringify(report)}\n`);
} catch (e) {
  fail(`${file}: ${e.message}`);
}
