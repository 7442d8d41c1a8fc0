// Read an MCAP file twice with Foxglove's @mcap/core and print what was found, as JSON:
//  - indexed: through the summary and indexes (McapIndexedReader), as Foxglove opens a file;
//  - stream: record by record with every CRC checked (McapStreamReader, validateCrcs).
// Usage: node read_mcap.mjs FILE.mcap
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import lz4 from "lz4js";

const decompressHandlers = {
  zstd: (data, size) => zstdDecompress(data, new Uint8Array(Number(size))),
  lz4: (data) => Uint8Array.from(lz4.decompress(data)),
};

function tally(byTopic, topic, message) {
  const entry = (byTopic[topic] ??= { count: 0, bytes: 0, first: null, last: null });
  entry.count += 1;
  entry.bytes += message.data.byteLength;
  const t = message.logTime.toString();
  if (entry.first === null || BigInt(t) < BigInt(entry.first)) entry.first = t;
  if (entry.last === null || BigInt(t) > BigInt(entry.last)) entry.last = t;
}

async function indexed(path) {
  const handle = await open(path, "r");
  const readable = {
    size: async () => BigInt((await handle.stat()).size),
    read: async (offset, size) => {
      const buffer = new Uint8Array(Number(size));
      await handle.read(buffer, 0, Number(size), Number(offset));
      return buffer;
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const byTopic = {};
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    tally(byTopic, reader.channelsById.get(message.channelId).topic, message);
  }
  const metadata = [];
  for await (const record of reader.readMetadata()) metadata.push(record.name);
  const attachments = [];
  for await (const record of reader.readAttachments({ validateCrcs: true })) attachments.push(record.name);
  await handle.close();
  return {
    byTopic,
    profile: reader.header.profile,
    statistics: reader.statistics ? Number(reader.statistics.messageCount) : null,
    chunks: reader.chunkIndexes.length,
    metadata,
    attachments,
  };
}

async function stream(path) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(await readFile(path));
  const channels = new Map();
  const byTopic = {};
  let footer = false;
  for (let record; (record = reader.nextRecord()); ) {
    if (record.type === "Channel") channels.set(record.id, record.topic);
    else if (record.type === "Message") tally(byTopic, channels.get(record.channelId), record);
    else if (record.type === "Footer") footer = true;
  }
  return { byTopic, footer, done: reader.done() };
}

const path = process.argv[2];
console.log(JSON.stringify({ indexed: await indexed(path), stream: await stream(path) }));
