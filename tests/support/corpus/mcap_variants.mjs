// Write MCAP files record by record with Foxglove's @mcap/core (McapRecordBuilder, McapChunkBuilder), one
// per job, each with its own layout: the ways other MCAP writers lay a file out, which scanbatch must read.
//
// Usage: node mcap_variants.mjs JOBS.json
// JOBS.json: [{"path": ..., "records": [...], "layout": {...}}, ...]
//   records, in order: {"type": "Schema", id, name, encoding, data}, {"type": "Channel", id, schemaId, topic,
//     messageEncoding, metadata: [[k, v], ...]}, {"type": "Message", channelId, sequence, logTime, publishTime,
//     data}, {"type": "Attachment", name, mediaType, logTime, createTime, data}, {"type": "Metadata", name,
//     metadata: [[k, v], ...]}; data fields are base64, times decimal strings.
//   layout (every field optional, false/0 by default):
//     chunkMessages   messages per chunk (0: no chunks, every record in the data section)
//     definitionsOutside  schemas and channels in the data section even when messages are chunked
//     compression     "" or "lz4" for chunks
//     messageIndex, chunkIndex, statistics, repeatSchemas, repeatChannels, attachmentIndex, metadataIndex,
//     summaryOffsets  the optional records and indexes
//     pad             extra bytes at the end of every record that may have them (readers must skip them)
//     noCrcs          0 instead of the data section, summary, chunk and attachment CRCs
//     statisticsExtra messages the statistics count beyond those written (a file that lost some)
import { writeFile } from "node:fs/promises";
import { crc32, crc32Final, crc32Init, crc32Update } from "@foxglove/crc";
import { McapChunkBuilder, McapRecordBuilder, Opcode } from "@mcap/core";
import lz4 from "lz4js";

const bytes = (b64) => new Uint8Array(Buffer.from(b64, "base64"));
const pairs = (list) => new Map(list ?? []);

function parse(record) {
  switch (record.type) {
    case "Schema":
      return { ...record, data: bytes(record.data) };
    case "Channel":
      return { ...record, metadata: pairs(record.metadata) };
    case "Message":
      return {
        ...record,
        logTime: BigInt(record.logTime),
        publishTime: BigInt(record.publishTime),
        data: bytes(record.data),
      };
    case "Attachment":
      return {
        ...record,
        logTime: BigInt(record.logTime),
        createTime: BigInt(record.createTime),
        data: bytes(record.data),
      };
    case "Metadata":
      return { ...record, metadata: pairs(record.metadata) };
    default:
      throw new Error(`unknown record type ${record.type}`);
  }
}

class Layout {
  constructor(options) {
    this.o = options;
    this.out = new McapRecordBuilder({ padRecords: Boolean(options.pad) });
    this.chunk = undefined;
    this.chunkIndexes = [];
    this.attachmentIndexes = [];
    this.metadataIndexes = [];
    this.stats = {
      messageCount: 0n, schemaCount: 0, channelCount: 0, attachmentCount: 0, metadataCount: 0,
      chunkCount: 0, messageStartTime: undefined, messageEndTime: undefined, channelMessageCounts: new Map(),
    };
  }

  crc(data) {
    return this.o.noCrcs ? 0 : crc32(data);
  }

  openChunk() {
    if (!this.chunk) this.chunk = new McapChunkBuilder({ useMessageIndex: Boolean(this.o.messageIndex) });
    return this.chunk;
  }

  closeChunk() {
    const chunk = this.chunk;
    if (!chunk) return;
    this.chunk = undefined;
    const plain = chunk.buffer;
    const compression = this.o.compression ?? "";
    const data = compression === "lz4" ? Uint8Array.from(lz4.compress(plain)) : plain;
    const chunkStartOffset = BigInt(this.out.length);
    const chunkLength = this.out.writeChunk({
      compression,
      messageStartTime: chunk.messageStartTime,
      messageEndTime: chunk.messageEndTime,
      uncompressedCrc: this.crc(plain),
      uncompressedSize: BigInt(plain.byteLength),
      records: data,
    });
    const messageIndexOffsets = new Map();
    let messageIndexLength = 0n;
    for (const index of chunk.indices) {
      messageIndexOffsets.set(index.channelId, BigInt(this.out.length));
      messageIndexLength += this.out.writeMessageIndex(index);
    }
    this.stats.chunkCount += 1;
    if (this.o.chunkIndex) {
      this.chunkIndexes.push({
        messageStartTime: chunk.messageStartTime,
        messageEndTime: chunk.messageEndTime,
        chunkStartOffset,
        chunkLength,
        messageIndexOffsets,
        messageIndexLength,
        compression,
        compressedSize: BigInt(data.byteLength),
        uncompressedSize: BigInt(plain.byteLength),
      });
    }
  }

  add(record) {
    const chunked = this.o.chunkMessages > 0;
    const inChunk = chunked && !this.o.definitionsOutside;
    const s = this.stats;
    switch (record.type) {
      case "Schema":
        s.schemaCount += 1;
        if (inChunk) this.openChunk().addSchema(record);
        else this.out.writeSchema(record);
        break;
      case "Channel":
        s.channelCount += 1;
        if (inChunk) this.openChunk().addChannel(record);
        else this.out.writeChannel(record);
        break;
      case "Message": {
        s.messageCount += 1n;
        s.channelMessageCounts.set(record.channelId, (s.channelMessageCounts.get(record.channelId) ?? 0n) + 1n);
        if (s.messageStartTime === undefined || record.logTime < s.messageStartTime) s.messageStartTime = record.logTime;
        if (s.messageEndTime === undefined || record.logTime > s.messageEndTime) s.messageEndTime = record.logTime;
        if (chunked) {
          const chunk = this.openChunk();
          chunk.addMessage(record);
          if (chunk.numMessages >= this.o.chunkMessages) this.closeChunk();
        } else {
          this.out.writeMessage(record);
        }
        break;
      }
      case "Attachment": {
        this.closeChunk();
        s.attachmentCount += 1;
        const offset = BigInt(this.out.length);
        const length = this.out.writeAttachment(record);
        if (this.o.noCrcs) this.zeroAttachmentCrc(offset, length, record);
        if (this.o.attachmentIndex) {
          this.attachmentIndexes.push({
            offset, length, logTime: record.logTime, createTime: record.createTime,
            dataSize: BigInt(record.data.byteLength), name: record.name, mediaType: record.mediaType,
          });
        }
        break;
      }
      case "Metadata": {
        this.closeChunk();
        s.metadataCount += 1;
        const offset = BigInt(this.out.length);
        const length = this.out.writeMetadata(record);
        if (this.o.metadataIndex) this.metadataIndexes.push({ offset, length, name: record.name });
        break;
      }
    }
  }

  zeroAttachmentCrc(offset, length, record) {
    // The CRC follows the data; padding, when there is some, follows the CRC.
    const buffer = this.out.buffer;
    const end = Number(offset + length) - (this.o.pad ? 3 : 0);
    buffer.fill(0, end - 4, end);
    void record;
  }

  finish(records) {
    const out = this.out;
    this.closeChunk();
    out.writeDataEnd({ dataSectionCrc: this.crc(out.buffer) });
    const summaryStart = BigInt(out.length);
    const groups = [];
    const group = (opcode, write) => {
      const start = BigInt(out.length);
      write();
      const length = BigInt(out.length) - start;
      if (length > 0n) groups.push({ groupOpcode: opcode, groupStart: start, groupLength: length });
    };
    if (this.o.repeatSchemas) {
      group(Opcode.SCHEMA, () => records.filter((r) => r.type === "Schema").forEach((r) => out.writeSchema(r)));
    }
    if (this.o.repeatChannels) {
      group(Opcode.CHANNEL, () => records.filter((r) => r.type === "Channel").forEach((r) => out.writeChannel(r)));
    }
    if (this.o.statistics) {
      const s = this.stats;
      group(Opcode.STATISTICS, () =>
        out.writeStatistics({
          ...s,
          messageCount: s.messageCount + BigInt(this.o.statisticsExtra ?? 0),
          messageStartTime: s.messageStartTime ?? 0n,
          messageEndTime: s.messageEndTime ?? 0n,
        }),
      );
    }
    group(Opcode.CHUNK_INDEX, () => this.chunkIndexes.forEach((r) => out.writeChunkIndex(r)));
    group(Opcode.ATTACHMENT_INDEX, () => this.attachmentIndexes.forEach((r) => out.writeAttachmentIndex(r)));
    group(Opcode.METADATA_INDEX, () => this.metadataIndexes.forEach((r) => out.writeMetadataIndex(r)));
    const hasSummary = BigInt(out.length) !== summaryStart;
    let summaryOffsetStart = 0n;
    if (this.o.summaryOffsets && groups.length) {
      summaryOffsetStart = BigInt(out.length);
      groups.forEach((g) => out.writeSummaryOffset(g));
    }
    let summaryCrc = 0;
    if (!this.o.noCrcs) {
      const buffer = out.buffer;
      const footerHead = new DataView(new ArrayBuffer(25));
      footerHead.setUint8(0, Opcode.FOOTER);
      footerHead.setBigUint64(1, 20n, true);
      footerHead.setBigUint64(9, hasSummary ? summaryStart : 0n, true);
      footerHead.setBigUint64(17, summaryOffsetStart, true);
      let crc = crc32Init();
      crc = crc32Update(crc, buffer.subarray(Number(summaryStart)));
      crc = crc32Update(crc, new Uint8Array(footerHead.buffer));
      summaryCrc = crc32Final(crc);
    }
    out.writeFooter({ summaryStart: hasSummary ? summaryStart : 0n, summaryOffsetStart, summaryCrc });
    out.writeMagic();
    return out.buffer;
  }
}

function write(job) {
  const records = job.records.map(parse);
  const layout = new Layout(job.layout ?? {});
  layout.out.writeMagic();
  layout.out.writeHeader({ profile: job.profile ?? "", library: "scanbatch tests: @mcap/core record builder" });
  records.forEach((record) => layout.add(record));
  return layout.finish(records);
}

const jobs = JSON.parse(await (await import("node:fs/promises")).readFile(process.argv[2], "utf8"));
for (const job of jobs) await writeFile(job.path, write(job));
console.log(JSON.stringify({ written: jobs.length }));
